"""Contracts of the geometry layer that the accuracy tests do not pin, found by mutation testing
(scripts/mutation_score.py): what each validation refuses and names, what a copy keeps, where a
housing says a point is outside it, the parameters a calibration moves."""

import numpy as np
import pytest

from uw_stereo_addon import FlatPort, HousingGeometryError, RigFileError, StereoRig, water_index
from uw_stereo_addon.geometry.dome import DomePort
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.geometry.interface import FlatInterface
from uw_stereo_addon.geometry.ports import flat_port_from_world_plane, tangents_normal

TILTED = tangents_normal(0.1, -0.05)


def interface(**changes) -> FlatInterface:
    fields = dict(normal=TILTED, distance_m=0.2, glass_thickness_m=0.01, n_air=1.0003, n_glass=1.52, n_water=1.34)
    return FlatInterface(**(fields | changes))


def test_an_interface_moves_by_its_tangents_and_distance():
    i = interface()
    assert np.allclose(i.free_values(), [TILTED[0] / TILTED[2], TILTED[1] / TILTED[2], 0.2], atol=1e-15)
    assert np.allclose(i.free_values(), [0.1, -0.05, 0.2], atol=1e-15)
    moved = i.with_free([0.02, 0.03, 0.25])
    assert np.allclose(moved.free_values(), [0.02, 0.03, 0.25], atol=1e-15)
    assert np.allclose(moved.with_free(i.free_values()).normal, i.normal, atol=1e-15)
    assert i.with_free([0.0, 0.0, -1.0]).distance_m == 0.0  # clipped, not negative


@pytest.mark.parametrize("normal", [(0.0, 0.0, 2.0), (0.0, 1.0), (np.nan, 0.0, 1.0), (0.0, 0.6, 0.8 + 1e-6)])
def test_an_interface_refuses_a_normal_that_is_not_a_unit_vector(normal):
    with pytest.raises(HousingGeometryError, match=r"normal: expected a unit vector \(3,\) in the rig frame"):
        interface(normal=normal)


def test_an_interface_keeps_its_normal_as_a_read_only_float_array():
    i = interface(normal=[0, 0, 1])
    assert isinstance(i.normal, np.ndarray) and i.normal.dtype == float and not i.normal.flags.writeable
    with pytest.raises(ValueError):
        i.normal[0] = 0.5


def test_interface_equality_is_every_parameter():
    i = interface()
    assert i.equals(interface())
    assert not i.equals(interface(normal=(0.0, 0.0, 1.0)))
    assert not i.equals(interface(n_glass=1.5))
    assert not i.equals(i.port_for())  # a port is not an interface
    d = DomePort(centre_m=(0.0, 0.0, 0.001), inner_radius_m=0.05, glass_thickness_m=0.007)
    assert d.equals(DomePort(centre_m=(0.0, 0.0, 0.001), inner_radius_m=0.05, glass_thickness_m=0.007))
    assert not d.equals(DomePort(centre_m=(0.0, 0.0, 0.002), inner_radius_m=0.05, glass_thickness_m=0.007))
    assert not d.equals(DomePort(centre_m=(0.0, 0.0, 0.001), inner_radius_m=0.05, glass_thickness_m=0.008))
    assert not d.equals(FlatPort(normal=(0.0, 0.0, 1.0), interface_distance_m=0.05, glass_thickness_m=0.007))


def test_the_ports_of_an_interface_carry_its_glass_and_indices():
    i = interface()
    for port in (i.port_for(), i.port_for(np.eye(3), [-0.25, 0.0, 0.0])):
        assert (port.glass_thickness_m, port.n_air, port.n_glass, port.n_water) == (0.01, 1.0003, 1.52, 1.34)
    assert np.allclose(i.port_for().normal, TILTED) and i.port_for().interface_distance_m == pytest.approx(0.2)


def test_flat_port_from_world_plane_defaults_and_units():
    port = flat_port_from_world_plane(np.eye(3).astype(int), [0, 0, 0], [0, 0, 1], 1, 0.01)
    assert (port.n_air, port.n_glass, port.n_water) == (1.0, 1.49, 1.333)
    assert port.interface_distance_m == 1.0 and np.array_equal(port.normal, [0.0, 0.0, 1.0])
    port = flat_port_from_world_plane(np.eye(3), [0.0, 0.0, 0.05], [0.0, 0.0, 1.0], 0.1, 0.01, n_air=1.0003,
                                      n_glass=1.52, n_water=1.34)
    assert (port.n_air, port.n_glass, port.n_water) == (1.0003, 1.52, 1.34)
    assert port.interface_distance_m == pytest.approx(0.15)


@pytest.mark.parametrize("R, T, normal, offset, match", [
    (np.diag([1.0, 1.0, -1.0]), np.zeros(3), (0, 0, 1), 0.1, "R: expected a 3x3 rotation"),
    (np.eye(3) * 1.001, np.zeros(3), (0, 0, 1), 0.1, "R: expected a 3x3 rotation"),
    (np.full((3, 3), np.nan), np.zeros(3), (0, 0, 1), 0.1, "R: expected a 3x3 rotation"),
    (np.eye(2), np.zeros(3), (0, 0, 1), 0.1, "R: expected a 3x3 rotation"),
    (np.eye(3), np.zeros(2), (0, 0, 1), 0.1, "T: expected 3 finite numbers"),
    (np.eye(3), [0.0, np.inf, 0.0], (0, 0, 1), 0.1, "T: expected 3 finite numbers"),
    (np.eye(3), np.zeros(3), (0, 0, 1.1), 0.1, "normal_world: expected a unit vector"),
    (np.eye(3), np.zeros(3), (0, 1), 0.1, "normal_world: expected a unit vector"),
    (np.eye(3), np.zeros(3), (0, np.nan, 1), 0.1, "normal_world: expected a unit vector"),
    (np.eye(3), np.zeros(3), (0, 0, 1), np.nan, "offset_m: expected a finite distance"),
    (np.eye(3), np.zeros(3), (0, 0, 1), -0.25, "the camera centre is 0.25 m beyond the wall's inner surface"),
])
def test_flat_port_from_world_plane_names_what_is_wrong(R, T, normal, offset, match):
    with pytest.raises(HousingGeometryError, match=match):
        flat_port_from_world_plane(R, T, normal, offset, 0.01)


def test_a_camera_on_the_wall_is_at_distance_zero():
    assert flat_port_from_world_plane(np.eye(3), np.zeros(3), (0, 0, 1), 0.0, 0.01).interface_distance_m == 0.0


def test_water_index_defaults_and_validity_range():
    assert water_index() == water_index(20.0, 0.0, 550.0)
    for args in ((0.0, 0.0, 550.0), (30.0, 35.0, 400.0), (15.0, 0.0, 700.0)):
        assert 1.32 < water_index(*args) < 1.35
    for args, name in (((-0.01, 0.0, 550.0), "temperature_c"), ((30.01, 0.0, 550.0), "temperature_c"),
                       ((20.0, -0.1, 550.0), "salinity_psu"), ((20.0, 35.1, 550.0), "salinity_psu"),
                       ((20.0, 0.0, 399.0), "wavelength_nm"), ((20.0, 0.0, 701.0), "wavelength_nm")):
        with pytest.raises(HousingGeometryError, match=f"^{name}: .* outside the validity range"):
            water_index(*args)


def test_a_dome_says_which_points_are_in_the_water():
    dome = DomePort(centre_m=(0.001, 0.0, -0.004), inner_radius_m=0.05, glass_thickness_m=0.007)
    c, r = dome.centre_m, dome.outer_radius_m
    points = np.array([[0.0, 0.0, 1.0],  # far ahead
                       [0.0, 0.0, c[2] + 0.5 * r],  # in the glass
                       [c[0], c[1] + r * (1 - 1e-9), c[2] + 1e-3],  # just inside the outer sphere
                       [c[0], c[1] + r * (1 + 1e-9) + 1e-6, 0.0],  # beside the lens, at z = 0
                       [0.0, 0.0, -1.0]])  # behind
    assert dome.in_water(points).tolist() == [True, False, False, False, False]
    assert dome.in_water(points.reshape(5, 1, 3)).shape == (5, 1)
    with pytest.raises(Exception, match="points_cam"):
        dome.in_water(np.zeros((4, 2)))
    with pytest.raises(Exception, match="points_cam"):
        dome.air_directions(np.zeros((4, 2)))


def test_points_a_dome_camera_cannot_see_are_invalid_not_wrong():
    cam = example_rig("dome").left
    c, r = cam.port.centre_m, cam.port.outer_radius_m
    inside = np.array([[0.0, 0.0, c[2] + 0.5 * r], [0.0, 0.0, -1.0], [np.nan, 0.0, 1.0]])
    seen = np.array([[0.05, -0.02, 1.5], [-0.3, 0.2, 2.0]])
    projection = cam.project(np.vstack([inside, seen]))
    assert projection.valid.tolist() == [False, False, False, True, True]
    assert np.all(np.isnan(projection.pixels[:3]))
    back = cam.backproject(projection.pixels[3:])
    # the traced rays pass through the points
    to_point = seen - back.origins
    along = np.einsum("ij,ij->i", to_point, back.directions)
    assert np.abs(to_point - along[:, None] * back.directions).max() < 1e-9


def test_a_centred_dome_sees_straight_through():
    """On the axis of a centred dome the rays are not bent: the plane of the light path is
    undefined there, and the solver must take any plane."""
    dome = DomePort(centre_m=(0.0, 0.0, 0.0), inner_radius_m=0.05, glass_thickness_m=0.007)
    points = np.array([[0.0, 0.0, 2.0], [0.0, 1e-20, 3.0], [0.3, -0.1, 2.0]])
    d = dome.air_directions(points)
    assert np.allclose(d, points / np.linalg.norm(points, axis=1, keepdims=True), atol=1e-12)


def test_a_scaled_rig_keeps_everything_but_the_pixels():
    for housing in ("thick_far", "tank"):
        rig = example_rig(housing)
        half = rig.scaled(0.5)
        assert np.array_equal(half.R, rig.R) and np.array_equal(half.T, rig.T)
        assert half.metadata == rig.metadata and half.metadata is not rig.metadata
        assert (half.interface is None) == (rig.interface is None)
        if rig.interface is not None:
            assert half.interface.equals(rig.interface)
        assert half.left.port.equals(rig.left.port) and half.right.port.equals(rig.right.port)
        assert half.left.pinhole.fx == pytest.approx(rig.left.pinhole.fx / 2)
        assert half.left.image_size == (rig.left.image_size[0] // 2, rig.left.image_size[1] // 2)


def test_a_rig_with_other_housings_is_named_as_asked():
    rig = example_rig("thick_far")
    assert rig.with_housings(lambda p: p, name="copy").metadata == {"name": "copy"}
    assert rig.with_housings(lambda p: p).metadata == {}
    assert rig.in_air(True, "dry").metadata == {"name": "dry"}
    assert rig.in_air(False, "bare").metadata == {"name": "bare"}


def test_an_interface_block_without_a_field_is_named_once():
    d = example_rig("tank").to_dict()
    del d["interface"]["type"]
    with pytest.raises(RigFileError, match=r"^interface\.type: missing field"):
        StereoRig.from_dict(d)
    d = example_rig("tank").to_dict()
    del d["interface"]["glass_thickness_m"]
    with pytest.raises(RigFileError, match=r"^interface\.glass_thickness_m: missing field"):
        StereoRig.from_dict(d)


@pytest.mark.parametrize("housing, side", [("thick_far", "left"), ("dome", "right")])
def test_a_port_block_without_a_field_is_named_once(housing, side):
    d = example_rig(housing).to_dict()
    del d[side]["port"]["glass_thickness_m"]
    with pytest.raises(RigFileError, match=rf"^{side}\.port\.glass_thickness_m: missing field"):
        StereoRig.from_dict(d)
    d = example_rig(housing).to_dict()
    d[side]["port"]["glass_thickness_m"] = -0.001
    with pytest.raises(RigFileError, match=rf"^{side}\.port\.glass_thickness_m"):
        StereoRig.from_dict(d)
