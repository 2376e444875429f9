"""Load torque profiles: steps, powder brake, driving load, viscous friction."""

from imdrive_sensorless.core.drive.load import LoadProfile
import pytest


def test_steps_and_viscous():
    ld = LoadProfile(steps=((2.0, 5.0), (13.0, 0.0)), viscous_n_m_s=0.01)
    assert ld.torque(1.0, 0.0) == 0.0
    assert ld.torque(2.0, 0.0) == 5.0
    assert ld.torque(5.0, 100.0) == pytest.approx(6.0)
    assert ld.torque(13.5, -10.0) == pytest.approx(-0.1)


def test_powder_brake_opposes_motion_and_is_smooth_through_zero():
    ld = LoadProfile(steps=((0.0, 4.0),), mode='brake', brake_smooth_rad_s=0.5)
    assert ld.torque(1.0, 3.0) == pytest.approx(4.0, rel=1e-4)
    assert ld.torque(1.0, -3.0) == pytest.approx(-4.0, rel=1e-4)
    assert ld.torque(1.0, 0.0) == 0.0
    assert abs(ld.torque(1.0, 0.05)) < 0.5


def test_driving_load_is_a_negative_constant_torque():
    ld = LoadProfile(steps=((1.0, -5.0),))
    assert ld.torque(2.0, 3.0) == -5.0 and ld.torque(2.0, -3.0) == -5.0


def test_bad_profiles():
    with pytest.raises(ValueError, match='mode'):
        LoadProfile(mode='water')
    with pytest.raises(ValueError, match='increasing'):
        LoadProfile(steps=((2.0, 1.0), (1.0, 0.0)))
    with pytest.raises(ValueError, match='brake'):
        LoadProfile(steps=((0.0, -1.0),), mode='brake')
    with pytest.raises(ValueError, match='load.steps'):
        LoadProfile.from_mapping({'steps': [[1.0]]})
    with pytest.raises(ValueError, match='torque_max'):
        LoadProfile.from_mapping({'torque_max': 3})
    assert LoadProfile.from_mapping({'steps': [[1, 2]], 'mode': 'brake'}).steps == ((1.0, 2.0),)
