"""
``imdrive-stack``: the plant, estimator and controller nodes in one process on one executor.

The same node classes as the three executables, still talking over topics (intra-process DDS),
for speed when nobody needs them apart; ``--ros-args --params-file`` files keyed by node name
configure each, as for the separate processes. Both ways give the same numbers.
"""

from __future__ import annotations

from ._common import spin_nodes
from .controller_node import ControllerNode
from .estimator_node import EstimatorNode
from .plant_node import PlantNode


def main(args=None) -> None:
    """Entry point of ``imdrive-stack`` (``ros2 run imdrive_sensorless imdrive-stack``)."""
    raise SystemExit(spin_nodes([PlantNode, EstimatorNode, ControllerNode], args))


if __name__ == '__main__':
    main()
