"""The port abstraction (issue 15): dome ports and the shared flat interface beside the flat port.

Exactness against Snell's law and the independent Fermat solver, limit cases, rig files v2 (and v1
still loading), the refractive-COLMAP strings, and the calibration's port-generic parameters.
"""

import json

import numpy as np
import pytest

from uw_stereo_addon import FlatPort, PinholeCamera, RefractiveCamera, StereoRig, normal_from_tilt
from uw_stereo_addon.calibration.observations import MonoView, StereoView
from uw_stereo_addon.calibration.refractive import HousingFacts, calibrate_refractive
from uw_stereo_addon.errors import HousingGeometryError, RigFileError
from uw_stereo_addon.geometry.dome import DomePort
from uw_stereo_addon.geometry.fermat import fermat_project
from uw_stereo_addon.geometry.interface import FlatInterface
from uw_stereo_addon.geometry.poses import rotation_from_axis_angle
from uw_stereo_addon.geometry.refraction_table import points_at_depth
from uw_stereo_addon.geometry.rig import colmap_port
from uw_stereo_addon.reconstruction.triangulation import triangulate
from uw_stereo_addon.reconstruction.uncertainty import perturbed

K = [[1400.0, 0.0, 803.2], [0.0, 1395.0, 596.7], [0.0, 0.0, 1.0]]
PIN = PinholeCamera(K=K, image_size=(1600, 1200), dist=(-0.08, 0.03, 0.0006, -0.0004, 0.005))


def random_dome(rng) -> DomePort:
    """The issue's range: decentring up to 2 mm lateral, -6..+4 mm axial, radius ~50 mm, 5-8 mm glass."""
    lateral = rng.uniform(0.0, 0.002) * np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a)])
    return DomePort(centre_m=(*lateral, rng.uniform(-0.006, 0.004)), inner_radius_m=rng.uniform(0.04, 0.06),
                    glass_thickness_m=rng.uniform(0.005, 0.008), n_glass=rng.uniform(1.45, 1.6),
                    n_water=rng.uniform(1.329, 1.345))


def test_dome_round_trip_whole_image(rng):
    """project(backproject(px)) == px within 1e-9 px every 20 px over the image, at 0.1-20 m."""
    px = PIN.pixel_grid(20.0)
    for port in [random_dome(rng) for _ in range(8)] + [DomePort(centre_m=(0.002, 0.0, -0.006), inner_radius_m=0.05,
                                                                  glass_thickness_m=0.008)]:
        cam = RefractiveCamera(pinhole=PIN, port=port)
        for depth in (0.1, 0.3, 1.0, 3.0, 20.0):
            proj = cam.project(points_at_depth(cam, px, depth))
            assert proj.valid.all()
            assert np.abs(proj.pixels - px).max() < 1e-9, (port.describe(), depth)


def test_dome_matches_the_fermat_reference(rng):
    """The forward solve against the least-optical-path solver (no Snell's law, no plane reduction)."""
    cam = RefractiveCamera(pinhole=PIN, port=random_dome(rng))
    px = rng.uniform([0.0, 0.0], [1599.0, 1199.0], (40, 2))
    X = points_at_depth(cam, px, 1.0) * rng.uniform(0.3, 8.0, (40, 1))  # off the rays: any points in water
    X = X[cam.in_water(X)]
    np.testing.assert_allclose(fermat_project(cam, X), cam.project(X).pixels, atol=1e-9)


def test_centred_dome_bends_nothing(rng):
    port = DomePort(centre_m=(0.0, 0.0, 0.0), inner_radius_m=0.05, glass_thickness_m=0.007)
    cam = RefractiveCamera(pinhole=PIN, port=port)
    px = PIN.pixel_grid(80.0).reshape(-1, 2)
    rays = cam.backproject(px)
    np.testing.assert_allclose(rays.directions, PIN.backproject(px), atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(rays.origins, axis=1), port.outer_radius_m, atol=1e-14)
    X = rng.uniform([-1.0, -0.8, 0.5], [1.0, 0.8, 5.0], (500, 3))
    np.testing.assert_allclose(cam.project(X).pixels, PIN.project(X), atol=1e-9)


def test_dome_obeys_snell_at_both_spheres(rng):
    """n1 sin(a1) = n2 sin(a2) against each sphere's normal, at the inner and outer surface."""
    port = random_dome(rng)
    v = PIN.backproject(PIN.pixel_grid(60.0).reshape(-1, 2))
    rays = port.trace(v)
    c = port.centre_m
    # the glass segment: from the inner-sphere hit to the outer one
    vc = v @ c
    a = v * (vc + np.sqrt(vc * vc - c @ c + port.inner_radius_m ** 2))[:, None]
    g = rays.origins - a
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    for d1, d2, point, radius, n1, n2 in ((v, g, a, port.inner_radius_m, port.n_air, port.n_glass),
                                          (g, rays.directions, rays.origins, port.outer_radius_m, port.n_glass,
                                           port.n_water)):
        normal = (point - c) / radius
        np.testing.assert_allclose(np.linalg.norm(point - c, axis=1), radius, atol=1e-14)
        s1 = np.linalg.norm(np.cross(d1, normal), axis=1)
        s2 = np.linalg.norm(np.cross(d2, normal), axis=1)
        assert np.abs(n1 * s1 - n2 * s2).max() < 1e-12
        assert np.abs(np.einsum("ij,ij->i", np.cross(d1, d2), normal)).max() < 1e-12  # coplanar


@pytest.mark.parametrize("kwargs, message", [
    ({"centre_m": (0.0, 0.0, 0.06)}, "lens would be outside"),
    ({"inner_radius_m": 0.0}, "inner radius must be > 0"),
    ({"glass_thickness_m": -0.001}, "glass_thickness_m"),
    ({"centre_m": (0.0, 0.0)}, "centre_m: expected 3"),
    ({"n_water": 0.9}, "n_water"),
])
def test_dome_refuses_impossible_housings(kwargs, message):
    args = {"centre_m": (0.0, 0.0, -0.005), "inner_radius_m": 0.05, "glass_thickness_m": 0.007} | kwargs
    with pytest.raises(HousingGeometryError, match=message):
        DomePort(**args)


def test_points_inside_the_dome_have_no_pixel():
    port = DomePort(centre_m=(0.001, 0.0, -0.004), inner_radius_m=0.05, glass_thickness_m=0.007)
    cam = RefractiveCamera(pinhole=PIN, port=port)
    inside = np.array([[0.0, 0.0, 0.02], [0.01, 0.0, 0.04]])
    assert not cam.in_water(inside).any()
    assert np.isnan(cam.project(inside).pixels).all()
    assert cam.in_water(np.array([0.0, 0.0, port.water_depth_m + 1e-6]))


# ---------------------------------------------------------------------- shared interface
def tank_rig(**kwargs) -> StereoRig:
    interface = FlatInterface(normal=normal_from_tilt(8.0, 30.0), distance_m=0.25, glass_thickness_m=0.01,
                              n_glass=1.49, n_water=1.333, **kwargs)
    R = rotation_from_axis_angle([0.0, -0.08, 0.01])
    return StereoRig(left=RefractiveCamera(pinhole=PIN), right=RefractiveCamera(pinhole=PIN), R=R,
                     T=[-0.2, 0.002, 0.01], interface=interface)


def test_interface_is_one_plane_for_both_cameras():
    """Both derived ports are the same world plane: a point on it in the rig frame lies on each
    camera's inner glass surface."""
    rig = tank_rig()
    itf = rig.interface
    on_plane = itf.distance_m * itf.normal + np.cross(itf.normal, [1.0, 0.0, 0.0]) * 0.05
    for cam, P in ((rig.left, on_plane), (rig.right, rig.right_from_left(on_plane))):
        assert isinstance(cam.port, FlatPort)
        assert abs(P @ cam.port.normal - cam.port.interface_distance_m) < 1e-12
    # a port given with a camera is replaced by the derived one
    other = StereoRig(left=RefractiveCamera(pinhole=PIN, port=FlatPort(normal=(0, 0, 1.0), interface_distance_m=0.01,
                                                                      glass_thickness_m=0.0)),
                      right=rig.right, R=rig.R, T=rig.T, interface=itf)
    assert other.left.port.equals(rig.left.port)


def test_interface_rig_triangulates_exactly(rng):
    rig = tank_rig()
    X = rng.uniform([-0.3, -0.2, 0.6], [0.3, 0.2, 2.0], (80, 3))
    left, right = rig.left.project(X), rig.right.project(rig.right_from_left(X))
    seen = left.valid & right.valid
    assert seen.sum() > 40
    np.testing.assert_allclose(triangulate(rig, left.pixels[seen], right.pixels[seen]).points, X[seen], atol=1e-9)


# ---------------------------------------------------------------------- rig files
def dome_rig() -> StereoRig:
    return StereoRig(left=RefractiveCamera(pinhole=PIN, port=DomePort(centre_m=(0.001, -0.0005, -0.005),
                                                                       inner_radius_m=0.05, glass_thickness_m=0.007)),
                     right=RefractiveCamera(pinhole=PIN, port=DomePort(centre_m=(-0.0012, 0.0, 0.003),
                                                                        inner_radius_m=0.0501, glass_thickness_m=0.0069)),
                     R=rotation_from_axis_angle([0.01, -0.05, 0.0]), T=[-0.3, 0.001, 0.002])


@pytest.mark.parametrize("make", [dome_rig, tank_rig])
def test_rig_v2_round_trip_is_exact(tmp_path, make):
    rig = make()
    back = StereoRig.load_json(rig.save_json(tmp_path / "rig.json"))
    assert back.equals(rig) and back.left.port.equals(rig.left.port) and back.right.port.equals(rig.right.port)
    data = json.loads((tmp_path / "rig.json").read_text())
    assert data["schema_version"] == 2


def test_v1_rig_file_still_loads_and_v1_has_no_domes(tmp_path):
    data = StereoRig(left=RefractiveCamera(pinhole=PIN, port=FlatPort(normal=(0, 0, 1.0), interface_distance_m=0.03,
                                                                     glass_thickness_m=0.01)),
                     right=RefractiveCamera(pinhole=PIN)).to_dict()
    data["schema_version"] = 1
    del data["interface"]
    path = tmp_path / "v1.json"
    path.write_text(json.dumps(data))
    assert StereoRig.load_json(path).left.port.interface_distance_m == 0.03
    data["left"]["port"] = dome_rig().left.port.to_dict()
    path.write_text(json.dumps(data))
    with pytest.raises(RigFileError, match="schema_version 1 have 'flat' ports"):
        StereoRig.load_json(path)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["left"]["port"].pop("centre_m"), "left.port.centre_m: missing field"),
    (lambda d: d["left"]["port"].update(type="hemisphere"), "left.port.type"),
    (lambda d: d["left"]["port"].update(inner_radius_m=0.001), "left.port.centre_m: the dome centre"),
    (lambda d: d.update(interface={"type": "curved"}), "interface.type"),
])
def test_bad_v2_fields_are_named(tmp_path, edit, message):
    data = dome_rig().to_dict()
    edit(data)
    path = tmp_path / "rig.json"
    path.write_text(json.dumps(data))
    with pytest.raises(RigFileError, match=message):
        StereoRig.load_json(path)


def test_colmap_port_strings():
    dome = dome_rig().left.port
    words = colmap_port(dome).split()
    assert words[0] == "DOMEPORT"
    assert [float(w) for w in words[1:]] == [*dome.centre_m, dome.inner_radius_m, dome.glass_thickness_m,
                                             dome.n_air, dome.n_glass, dome.n_water]
    flat = tank_rig().right.port
    words = colmap_port(flat).split()
    assert words[0] == "FLATPORT"
    assert [float(w) for w in words[1:]] == [*flat.normal, flat.interface_distance_m, flat.glass_thickness_m,
                                             flat.n_air, flat.n_glass, flat.n_water]


def test_opencv_yaml_carries_the_dome(tmp_path):
    import cv2

    path = dome_rig().export_opencv_yaml(tmp_path / "rig.yaml")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("port1_type").string() == "dome"
    assert fs.getNode("port1_colmap").string().startswith("DOMEPORT ")
    np.testing.assert_allclose(fs.getNode("port2_centre_m").mat().ravel(), dome_rig().right.port.centre_m)
    fs.release()


# ---------------------------------------------------------------------- port-generic parameters
def test_perturbed_moves_each_port_type_by_its_own_parameters():
    rig = dome_rig()
    moved = perturbed(rig, "left.centre_z_m", 0.001)
    assert moved.left.port.centre_m[2] == pytest.approx(rig.left.port.centre_m[2] + 0.001)
    tank = tank_rig()
    farther = perturbed(tank, "interface.distance_m", 0.002)
    assert farther.interface.distance_m == pytest.approx(0.252)
    assert farther.right.port.interface_distance_m != tank.right.port.interface_distance_m
    wetter = perturbed(tank, "n_water", 0.01)
    assert wetter.left.port.n_water == wetter.right.port.n_water == pytest.approx(1.343)
    with pytest.raises(RigFileError, match="dome port: centre_x_m"):
        perturbed(rig, "left.interface_distance_m", 0.001)


def board_views(rig, rng, n=12, mono=False, noise=0.1):
    """Views of a 9x6 board (40 mm) at 0.6-2.5 m, tilted, projected exactly, plus pixel noise."""
    g = np.stack(np.meshgrid(np.arange(9), np.arange(6)), -1).reshape(-1, 2) * 0.04
    obj = np.column_stack([g - g.mean(0), np.zeros(len(g))])
    views = []
    for k in range(n):
        R = rotation_from_axis_angle(rng.uniform(-0.5, 0.5, 3))
        t = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), rng.uniform(0.6, 2.5)])
        X = obj @ R.T + t
        left = rig.left.project(X).pixels + rng.normal(0, noise, (len(X), 2))
        if mono:
            views.append(MonoView(name=f"v{k}", ids=np.arange(len(X)), object_points=obj, pixels=left))
        else:
            right = rig.right.project(rig.right_from_left(X)).pixels + rng.normal(0, noise, (len(X), 2))
            views.append(StereoView(name=f"v{k}", ids=np.arange(len(X)), object_points=obj, left=left, right=right))
    return views


def test_single_camera_dome_calibration_recovers_the_decentring(rng):
    """A solver check on exact projections with 0.1 px noise (scene truth of renders is the
    benchmark's job): the decentring within 2 sigma, the sigma below 1 mm."""
    rig = dome_rig()
    truth = rig.left.port
    facts = HousingFacts(glass_thickness_m=truth.glass_thickness_m, n_glass=truth.n_glass, n_water=truth.n_water,
                         dome_inner_radius_m=truth.inner_radius_m)
    result = calibrate_refractive(PIN, None, np.eye(3), np.zeros(3), board_views(rig, rng, mono=True), (facts,))
    for axis, true in zip("xyz", truth.centre_m):
        value, sigma = result.parameters[f"left.centre_{axis}_m"]
        assert abs(value - true) < max(2 * sigma, 1e-5), (axis, value, true, sigma)
        assert sigma < 1e-3
    assert result.rms_px < 0.2


def test_shared_interface_calibration_has_three_parameters(rng):
    rig = tank_rig()
    facts = (HousingFacts(glass_thickness_m=0.01, n_glass=1.49, n_water=1.333, initial_distance_m=0.2),)
    result = calibrate_refractive(PIN, PIN, rig.R, rig.T, board_views(rig, rng), facts, shared_interface=True)
    assert [n for n in result.parameters if n.startswith("interface.") and not n.endswith(("_deg", "normal"))] == \
        ["interface.tilt_a", "interface.tilt_b", "interface.distance_m"]
    d, sd = result.parameters["interface.distance_m"]
    assert abs(d - 0.25) < max(3 * sd, 1e-4), (d, sd)
    assert result.rig.interface is not None
    assert abs(result.parameters["interface.tilt_deg"][0] - 8.0) < 0.1
