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



def test_flat_port_from_world_plane():
    """A wall given in a world frame becomes the camera's port: d is the centre's distance from the
    wall's inner surface, the normal is the world normal in the camera frame, and the exact rays,
    taken back to the world, bend by Snell's law about the world normal at the world's surfaces."""
    from uw_stereo_addon.geometry.camera import PinholeCamera
    from uw_stereo_addon.geometry.ports import flat_port_from_world_plane
    from uw_stereo_addon.geometry.poses import rotation_from_axis_angle
    from uw_stereo_addon.geometry.refractive import RefractiveCamera

    p = flat_port_from_world_plane(np.eye(3), [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05, 0.01)
    np.testing.assert_allclose(p.normal, [0.0, 0.0, 1.0])
    assert p.interface_distance_m == pytest.approx(0.05) and p.glass_thickness_m == 0.01

    # a camera at C = (0.4, 0.1, 0.2) m looking roughly along -x (camera y = world -z), turned by ~18
    # degrees, through the wall whose inner surface is x = 0.15 m (normal -x, into the water): d = 0.25 m
    looking_along_minus_x = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    R = rotation_from_axis_angle([0.05, 0.3, -0.1]) @ looking_along_minus_x
    C = np.array([0.4, 0.1, 0.2])
    T = -R @ C
    n_w = np.array([-1.0, 0.0, 0.0])
    port = flat_port_from_world_plane(R, T, n_w, -0.15, 0.003, n_glass=1.49, n_water=1.33)
    assert port.interface_distance_m == pytest.approx(0.25, abs=1e-12)
    np.testing.assert_allclose(port.normal, R @ n_w, atol=1e-15)
    assert 15.0 < port.tilt_deg < 20.0
    assert (port.glass_thickness_m, port.n_air, port.n_glass, port.n_water) == (0.003, 1.0, 1.49, 1.33)

    rng = np.random.default_rng(3)
    pinhole = PinholeCamera(K=[[800, 0, 320], [0, 800, 240], [0, 0, 1]], image_size=(640, 480))
    px = rng.uniform([0, 0], [639, 479], (50, 2))
    rays = RefractiveCamera(pinhole=pinhole, port=port).backproject(px)
    assert rays.valid.all()
    # the same light path traced by hand in the world frame
    v_air = pinhole.backproject(px) @ R
    inner = C + v_air * ((0.15 - C[0]) / v_air[:, 0])[:, None]
    outer = (rays.origins - T) @ R
    np.testing.assert_allclose(outer[:, 0], 0.147, atol=1e-12)  # on the water-side glass surface
    v_glass = (outer - inner) / np.linalg.norm(outer - inner, axis=1, keepdims=True)
    v_water = rays.directions @ R

    def sin_to_normal(v):
        return np.linalg.norm(np.cross(v, n_w), axis=1)

    np.testing.assert_allclose(1.49 * sin_to_normal(v_glass), sin_to_normal(v_air), atol=1e-9)
    np.testing.assert_allclose(1.33 * sin_to_normal(v_water), sin_to_normal(v_air), atol=1e-9)
    assert np.all(v_water @ n_w > 0)

    with pytest.raises(HousingGeometryError, match="water side"):
        flat_port_from_world_plane(R, T, n_w, -0.5, 0.003)  # the wall x = 0.5 m is behind the camera's centre
    with pytest.raises(HousingGeometryError, match="normal_world"):
        flat_port_from_world_plane(R, T, [-2.0, 0.0, 0.0], -0.15, 0.003)
    with pytest.raises(HousingGeometryError, match="R:"):
        flat_port_from_world_plane(-R, T, n_w, -0.15, 0.003)
    with pytest.raises(HousingGeometryError, match="must point forward"):
        flat_port_from_world_plane(R, T, -n_w, 0.6, 0.003)  # a wall x = 0.6 m, behind the camera
