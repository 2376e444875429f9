"""
``imdrive-stack``: the plant, estimator and controller nodes in one process on one executor.

The same node classes as the three executables, still talking over topics (intra-process DDS),
for speed when nobody needs them apart; ``--ros-args --params-file`` files keyed by node name
configure each, as for the separate processes. Both ways give the same numbers.
"""

from __future__ import annotations

from . import controller_node, estimator_node, plant_node
from .controller_node import ControllerNode
from .estimator_node import EstimatorNode
from .plant_node import PlantNode
from .spin import spin_nodes


def usage() -> str:
    """``imdrive-stack --help``: this, then each node's parameters (keyed by node name)."""
    head = (f'usage: imdrive-stack [--ros-args [--params-file FILE] ...]\n\n'
            f'{__doc__.strip()}\n')
    parts = [plant_node.usage(), estimator_node.usage(), controller_node.usage()]
    return head + '\n' + '\n\n'.join(p.split('\n\n', 1)[1] for p in parts)


def main(args=None) -> None:
    """Entry point of ``imdrive-stack`` (``ros2 run imdrive_sensorless imdrive-stack``)."""
    raise SystemExit(spin_nodes([PlantNode, EstimatorNode, ControllerNode], args,
                                usage=usage()))


if __name__ == '__main__':
    main()
