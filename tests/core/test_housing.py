"""FlatPort validation and the water-index formula."""

import numpy as np
import pytest

from uw_stereo_addon import FlatPort, HousingGeometryError, normal_from_tilt, water_index


def port(**over):
    kw = dict(normal=[0.0, 0.0, 1.0], interface_distance_m=0.03, glass_thickness_m=0.01)
    kw.update(over)
    return FlatPort(**kw)


@pytest.mark.parametrize("over, match", [
    (dict(normal=[0.0, 0.0, 1.01]), "normal: must be a unit vector"),
    (dict(normal=[0.0, 0.0, -1.0]), "normal: must point forward"),
    (dict(normal=[1.0, 0.0, 0.0]), "normal: must point forward"),
    (dict(normal=[0.0, 1.0]), "normal: expected 3 finite numbers"),
    (dict(normal=[np.nan, 0.0, 1.0]), "normal: expected 3 finite numbers"),
    (dict(interface_distance_m=-0.001), "interface_distance_m: must be a finite distance >= 0"),
    (dict(glass_thickness_m=-1e-6), "glass_thickness_m: must be a finite distance >= 0"),
    (dict(glass_thickness_m=np.inf), "glass_thickness_m"),
    (dict(n_glass=0.9), "n_glass: a refractive index must be finite and >= 1"),
    (dict(n_water=np.nan), "n_water"),
    (dict(n_air=0.99), "n_air"),
])
def test_invalid_port(over, match):
    with pytest.raises(HousingGeometryError, match=match):
        port(**over)


def test_port_properties():
    p = port(normal=normal_from_tilt(4.0, 30.0))
    assert p.tilt_deg == pytest.approx(4.0, abs=1e-12)
    assert p.outer_distance_m == pytest.approx(0.04)
    assert p.equals(port(normal=normal_from_tilt(4.0, 30.0)))
    assert not p.equals(port())
    np.testing.assert_allclose(normal_from_tilt(90.0, 90.0), [0.0, 1.0, 0.0], atol=1e-15)


def test_water_index_known_values():
    # pure water, 20 degC, sodium D line: 1.3330 (handbook value 1.33299)
    assert water_index(20.0, 0.0, 589.3) == pytest.approx(1.33299, abs=2e-4)
    # sea water is denser optically, colder water too, blue light refracts more
    assert water_index(15.0, 35.0, 550.0) > water_index(15.0, 0.0, 550.0) + 0.006
    assert water_index(5.0, 0.0, 550.0) > water_index(25.0, 0.0, 550.0)
    assert water_index(20.0, 0.0, 450.0) > water_index(20.0, 0.0, 650.0)


@pytest.mark.parametrize("args, match", [
    ((40.0, 0.0, 550.0), "temperature_c"),
    ((20.0, 50.0, 550.0), "salinity_psu"),
    ((20.0, 0.0, 900.0), "wavelength_nm"),
])
def test_water_index_refuses_extrapolation(args, match):
    with pytest.raises(HousingGeometryError, match=match):
        water_index(*args)
