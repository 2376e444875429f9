"""A short scenario file for the node tests."""

import pytest

SHORT = """
name: ros-short
description: 40 rad/s step at 0.5 s, for the node tests
duration_s: 0.7
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 40.0], [0.7, 40.0]]
load: {steps: [[0.6, 1.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}
"""


@pytest.fixture
def short_scenario(tmp_path):
    path = tmp_path / 'ros-short.yaml'
    path.write_text(SHORT)
    return path
