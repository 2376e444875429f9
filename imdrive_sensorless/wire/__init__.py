"""
The message contract the nodes and the bags share: topics, stamps, and the CDR layouts.

``topics`` names every topic with its type, frame and QoS; ``stamps`` maps sample ``k`` to
its header stamp and back; ``codec`` reads and writes one message in the XCDR1 layout. The
live nodes and the bag files use the same three modules. No ROS import here.
"""
