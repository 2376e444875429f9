"""The launch files' arguments: the XML and YAML variants declare the table's, word for word."""

from pathlib import Path
import xml.etree.ElementTree as ET

from imdrive_sensorless.nodes.launch_arguments import DRIVE
import yaml

LAUNCH = Path(__file__).resolve().parents[1] / 'launch'


def test_the_xml_and_yaml_drives_declare_the_tables_arguments():
    xml = [(a.get('name'), a.get('default'), a.get('description'))
           for a in ET.parse(LAUNCH / 'drive.launch.xml').getroot().iter('arg')]
    doc = yaml.safe_load((LAUNCH / 'drive.launch.yaml').read_text())['launch']
    yml = [(a['arg']['name'], str(a['arg']['default']), a['arg']['description'])
           for a in doc if 'arg' in a]
    assert xml == list(DRIVE)
    assert yml == list(DRIVE)
