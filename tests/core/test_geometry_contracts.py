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


def test_what_a_user_reads_of_each_housing():
    from uw_stereo_addon.geometry.rig import describe_camera

    flat = FlatPort(normal=tangents_normal(np.tan(np.radians(2.0)), 0.0), interface_distance_m=0.07,
                    glass_thickness_m=0.02, n_glass=1.52, n_water=1.34)
    assert flat.describe() == "flat port d=70.0 mm, t=20.0 mm, tilt=2.00 deg, n_glass=1.5200, n_water=1.3400"
    params = {"left.interface_distance_m": (0.07123, 0.00045), "left.tilt_deg": (1.987, 0.031)}
    assert flat.estimate_text(params, "left") == "d = 71.23 +- 0.45 mm, tilt = 1.99 +- 0.03 deg"
    assert flat.estimate_text(params, "left", truth=flat) == ("d = 71.23 +- 0.45 mm, tilt = 1.99 +- 0.03 deg "
                                                             "(true 70.00 mm, 2.00 deg)")
    dome = DomePort(centre_m=(0.0015, -0.001, -0.005), inner_radius_m=0.05, glass_thickness_m=0.007, n_glass=1.49)
    assert dome.describe() == ("dome port R=50.00 mm, t=7.00 mm, decentring (1.50, -1.00, -5.00) mm, "
                               "n_glass=1.4900, n_water=1.3330")
    dparams = {"right.centre_x_m": (0.00151, 0.0001), "right.centre_y_m": (-0.00098, 0.00012),
               "right.centre_z_m": (-0.0052, 0.0004)}
    assert dome.estimate_text(dparams, "right") == "centre (1.51, -0.98, -5.20) +- (0.10, 0.12, 0.40) mm"
    assert dome.estimate_text(dparams, "right", truth=dome).endswith(" mm (true (1.50, -1.00, -5.00) mm)")
    wall = interface()
    assert wall.describe() == ("shared flat interface 200.0 mm from the left camera, t=10.0 mm, "
                               f"{wall.tilt_deg:.2f} deg off its axis, n_glass=1.5200, n_water=1.3400")
    assert wall.estimate_text({"interface.distance_m": (0.2001, 0.0002), "interface.tilt_deg": (6.4, 0.02)}) == (
        "d = 200.10 +- 0.20 mm, tilt = 6.40 +- 0.02 deg")
    cam = example_rig("thick_far").left
    p = cam.pinhole
    assert describe_camera("left", cam) == (f"left: {p.image_size[0]}x{p.image_size[1]} px, fx={p.fx:.1f} "
                                            f"fy={p.fy:.1f} cx={p.cx:.1f} cy={p.cy:.1f} px; {cam.port.describe()}")
    bare = example_rig("air").right
    assert describe_camera("right", bare).endswith("px, in air (no housing)")
    assert bare.describe_port() == "in air (no housing)" and cam.describe_port() == cam.port.describe()


def test_poses_and_rotations():
    from uw_stereo_addon.geometry.poses import (Pose, axis_angle_from_rotation, nearest_rotation,
                                                rotation_from_axis_angle)

    R = rotation_from_axis_angle([0.1, -0.2, 0.3])
    pose = Pose(R=R, t=np.array([0.1, 0.2, 1.5]))
    M = pose.matrix()
    assert M.shape == (4, 4) and np.array_equal(M[:3, :3], R) and np.array_equal(M[:3, 3], pose.t)
    assert np.array_equal(M[3], [0.0, 0.0, 0.0, 1.0])
    X = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    assert np.allclose(pose.apply(X), (np.column_stack([X, np.ones(2)]) @ M.T)[:, :3], atol=1e-15)
    assert pose.to_dict() == {"R": R.tolist(), "t_m": [0.1, 0.2, 1.5]}
    assert np.allclose(axis_angle_from_rotation(R), [0.1, -0.2, 0.3], atol=1e-12)
    assert axis_angle_from_rotation(R.tolist()).shape == (3,)
    noisy = R + 1e-4 * np.arange(9).reshape(3, 3)
    Q = nearest_rotation(noisy)
    assert np.allclose(Q @ Q.T, np.eye(3), atol=1e-12) and np.linalg.det(Q) == pytest.approx(1.0)
    assert np.abs(Q - R).max() < 1e-3
    # a reflection's nearest rotation is a rotation, not the reflection
    F = nearest_rotation(np.diag([1.0, 1.0, -1.0]))
    assert np.linalg.det(F) == pytest.approx(1.0)
    assert np.allclose(nearest_rotation(R.astype(np.float32)), R, atol=1e-6)


def test_image_sizes_in_messages():
    from uw_stereo_addon.geometry.camera import _size_text

    assert _size_text((1600, 1200)) == "1600x1200 px"
    assert _size_text((10**12 - 1, 5)) == "999999999999x5 px"
    assert _size_text((10**12, 5)) == "(a 13-digit number)x5 px"


def test_a_rig_in_air_keeps_its_cameras_and_pose():
    rig = example_rig("dome")
    for dry in (rig.in_air(True), rig.in_air(False)):
        assert np.array_equal(dry.R, rig.R) and np.array_equal(dry.T, rig.T)
        assert dry.left.pinhole.equals(rig.left.pinhole) and dry.right.pinhole.equals(rig.right.pinhole)
    assert rig.in_air(False).metadata == {} and rig.in_air(True).metadata == {}


def test_the_pixel_grid_covers_the_image_to_its_last_pixel():
    pinhole = example_rig("air").scaled(0.01).left.pinhole  # 16x12 px
    grid = pinhole.pixel_grid(5.0)
    assert grid.shape == (4, 4, 2)
    assert grid[0, :, 0].tolist() == [0.0, 5.0, 10.0, 15.0] and grid[:, 0, 1].tolist() == [0.0, 5.0, 10.0, 11.0]
    assert pinhole.pixel_grid().shape == (12, 16, 2)  # every pixel by default
    assert pinhole.pixel_grid(3.0)[-1, -1].tolist() == [15.0, 11.0]


def test_the_opencv_yaml_has_opencv_shapes(tmp_path):
    import cv2

    rig = example_rig("dome")
    path = rig.export_opencv_yaml(tmp_path / "rig.yaml")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        assert fs.getNode("D1").mat().shape == (1, 8) and fs.getNode("T").mat().shape == (3, 1)
        assert fs.getNode("image_size1").mat().shape == (1, 2) and fs.getNode("image_size1").mat().dtype == np.int32
        assert fs.getNode("port1_centre_m").mat().shape == (1, 3)
        assert np.allclose(fs.getNode("port1_centre_m").mat().ravel(), rig.left.port.centre_m)
    finally:
        fs.release()


def test_the_fermat_reference_refuses_what_it_cannot_solve_and_gives_unit_directions():
    from uw_stereo_addon import RefractiveCamera, UWStereoError
    from uw_stereo_addon.geometry.fermat import fermat_air_direction, fermat_project

    cam = example_rig("thick_far").left
    d = fermat_air_direction(cam, [0.2, -0.1, 1.5])
    assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(fermat_project(cam, [[0.2, -0.1, 1.5]]), cam.project([[0.2, -0.1, 1.5]]).pixels, atol=1e-6)
    for port, match in ((None, "needs a port with glass of thickness t > 0"),
                        (FlatPort(normal=(0, 0, 1), interface_distance_m=0.05, glass_thickness_m=0.0),
                         "needs a port with glass of thickness t > 0"),
                        (FlatPort(normal=(0, 0, 1), interface_distance_m=0.0, glass_thickness_m=0.01),
                         "needs a flat port with d > 0")):
        with pytest.raises(UWStereoError, match=f"^the Fermat reference {match}$"):
            fermat_air_direction(RefractiveCamera(pinhole=cam.pinhole, port=port), [0.0, 0.0, 1.0])
    with pytest.raises(Exception, match="points_cam"):
        fermat_project(cam, np.zeros((2, 2)))


def test_with_housings_leaves_a_camera_in_air_in_air():
    import dataclasses

    from uw_stereo_addon import RefractiveCamera

    housed = example_rig("thick_far")
    rig = StereoRig(left=RefractiveCamera(pinhole=housed.left.pinhole), right=housed.right, R=housed.R, T=housed.T)
    thicker = rig.with_housings(lambda p: dataclasses.replace(p, glass_thickness_m=0.03))
    assert thicker.left.port is None and thicker.right.port.glass_thickness_m == 0.03


def test_rig_files_that_cannot_be_read_say_why(tmp_path):
    folder = tmp_path / "rig.json"
    folder.mkdir()
    with pytest.raises(RigFileError, match=r"rig\.json: cannot read the rig file \(Is a directory\)$"):
        StereoRig.load_json(folder)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(RigFileError, match=r"deep\.json: not a rig file \(lists or objects nested too deeply\)$"):
        StereoRig.load_json(deep)
    d = example_rig("tank").to_dict()
    d["interface"]["normal"] = [0.0, 0.0, 2.0]
    with pytest.raises(RigFileError, match=r"^interface\.normal: expected a unit vector"):
        StereoRig.from_dict(d)
