"""The exact flat-port camera: round trips, limit cases, Snell's law, Fermat reference, validity."""

import numpy as np

from uw_stereo_addon import FlatPort, PinholeCamera, RefractiveCamera, normal_from_tilt, refract
from uw_stereo_addon.geometry.fermat import fermat_project
from uw_stereo_addon.geometry.refraction_table import points_at_depth

K = [[1400.0, 0.0, 803.2], [0.0, 1395.0, 596.7], [0.0, 0.0, 1.0]]
DIST = (-0.08, 0.03, 0.0006, -0.0004, 0.005)
PIN = PinholeCamera(K=K, image_size=(1600, 1200), dist=DIST)


def random_port(rng, *, d=(0.0, 0.15), t=(0.0, 0.03)):
    return FlatPort(normal=normal_from_tilt(rng.uniform(0.0, 5.0), rng.uniform(0.0, 360.0)),
                    interface_distance_m=rng.uniform(*d), glass_thickness_m=rng.uniform(*t),
                    n_glass=rng.uniform(1.45, 1.8), n_water=rng.uniform(1.329, 1.345))


def test_round_trip_whole_image_over_parameter_space(rng):
    """project(backproject(px)) == px within 1e-6 px, every 20 px over the image, at depths 0.2-20 m,
    for d in [0, 150] mm, t in [0, 30] mm, tilt <= 5 deg, realistic indices (plus the extremes)."""
    px = PIN.pixel_grid(20.0)
    ports = [random_port(rng) for _ in range(12)]
    ports += [FlatPort(normal=normal_from_tilt(5.0, a), interface_distance_m=d, glass_thickness_m=t,
                       n_glass=1.8, n_water=1.345)
              for a, d, t in ((0.0, 0.0, 0.0), (45.0, 0.15, 0.03), (200.0, 0.0, 0.03), (300.0, 0.15, 0.0))]
    for port in ports:
        cam = RefractiveCamera(pinhole=PIN, port=port)
        for depth in (0.2, 0.5, 1.0, 3.0, 10.0, 20.0):
            proj = cam.project(points_at_depth(cam, px, depth))
            assert proj.valid.all()
            err = np.abs(proj.pixels - px).max()
            assert err < 1e-6, (port, depth, err)


def test_equal_indices_is_the_pinhole(rng):
    port = FlatPort(normal=normal_from_tilt(3.0, 10.0), interface_distance_m=0.05, glass_thickness_m=0.02,
                    n_air=1.0, n_glass=1.0, n_water=1.0)
    cam = RefractiveCamera(pinhole=PIN, port=port)
    X = rng.uniform([-1.0, -0.8, 0.5], [1.0, 0.8, 5.0], (1000, 3))
    np.testing.assert_allclose(cam.project(X).pixels, PIN.project(X), atol=1e-9)
    px = PIN.pixel_grid(50.0)
    rays = cam.backproject(px)
    np.testing.assert_allclose(rays.directions, PIN.backproject(px), atol=1e-15)
    # origins lie on the pinhole ray itself
    np.testing.assert_allclose(np.cross(rays.origins, rays.directions), 0.0, atol=1e-15)


def test_ray_along_normal_is_not_deflected():
    n = normal_from_tilt(4.0, 70.0)
    cam = RefractiveCamera(pinhole=PIN, port=FlatPort(normal=n, interface_distance_m=0.04,
                                                       glass_thickness_m=0.012, n_glass=1.52, n_water=1.34))
    px = PIN.project(n)
    rays = cam.backproject(px)
    np.testing.assert_allclose(rays.directions, n, atol=1e-12)
    np.testing.assert_allclose(rays.origins, n * 0.052, atol=1e-12)
    np.testing.assert_allclose(cam.project(n * 3.0).pixels, px, atol=1e-9)


def test_snell_law_at_every_interface(rng):
    """n1 sin(a1) = n2 sin(a2) to 1e-12, incident, refracted rays and normal coplanar."""
    port = random_port(rng, d=(0.01, 0.1), t=(0.005, 0.03))
    n = port.normal
    v_air = PIN.backproject(PIN.pixel_grid(50.0).reshape(-1, 2))
    v_glass, ok1 = refract(v_air, n, port.n_air / port.n_glass)
    v_water, ok2 = refract(v_glass, n, port.n_glass / port.n_water)
    assert ok1.all() and ok2.all()
    for (v1, n1), (v2, n2) in (((v_air, port.n_air), (v_glass, port.n_glass)),
                               ((v_glass, port.n_glass), (v_water, port.n_water))):
        sin1 = np.linalg.norm(np.cross(v1, n), axis=-1)
        sin2 = np.linalg.norm(np.cross(v2, n), axis=-1)
        assert np.abs(n1 * sin1 - n2 * sin2).max() < 1e-12
        np.testing.assert_allclose(np.linalg.norm(v2, axis=-1), 1.0, atol=1e-15)
        assert np.abs(np.einsum("ij,ij->i", np.cross(v1, v2), n[None].repeat(len(v1), 0))).max() < 1e-12
    rays = RefractiveCamera(pinhole=PIN, port=port).backproject(PIN.pixel_grid(50.0).reshape(-1, 2))
    np.testing.assert_allclose(rays.directions, v_water, atol=1e-15)
    np.testing.assert_allclose(rays.origins @ n, port.outer_distance_m, atol=1e-15)


def test_zero_thickness_is_one_interface(rng):
    """t = 0 equals a single air -> water interface, whatever the glass index."""
    n = normal_from_tilt(2.0, 120.0)
    a = RefractiveCamera(pinhole=PIN, port=FlatPort(normal=n, interface_distance_m=0.03, glass_thickness_m=0.0,
                                                     n_glass=1.7, n_water=1.335))
    b = RefractiveCamera(pinhole=PIN, port=FlatPort(normal=n, interface_distance_m=0.03, glass_thickness_m=0.0,
                                                     n_glass=1.335, n_water=1.335))
    X = rng.uniform([-1.0, -0.8, 0.5], [1.0, 0.8, 5.0], (1000, 3))
    np.testing.assert_allclose(a.project(X).pixels, b.project(X).pixels, atol=1e-9)
    px = PIN.pixel_grid(50.0)
    np.testing.assert_allclose(a.backproject(px).directions, b.backproject(px).directions, atol=1e-14)


def test_agrees_with_fermat_reference(rng):
    """The brute-force minimum of the optical path length gives the same pixels to 1e-6 px."""
    worst = 0.0
    for _ in range(8):
        cam = RefractiveCamera(pinhole=PIN, port=random_port(rng, d=(0.005, 0.15), t=(0.001, 0.03)))
        px = rng.uniform([0.0, 0.0], [1599.0, 1199.0], (15, 2))
        rays = cam.backproject(px)
        X = rays.origins + rng.uniform(0.2, 20.0, (15, 1)) * rays.directions
        ref = fermat_project(cam, X)
        worst = max(worst, np.abs(ref - cam.project(X).pixels).max())
    assert worst < 1e-6


def test_validity_mask():
    port = FlatPort(normal=[0.0, 0.0, 1.0], interface_distance_m=0.05, glass_thickness_m=0.02,
                    n_glass=1.5, n_water=1.333)
    cam = RefractiveCamera(pinhole=PIN, port=port)
    X = np.array([
        [0.0, 0.0, 1.0],      # fine
        [0.0, 0.0, 0.06],     # inside the glass
        [0.0, 0.0, -1.0],     # behind the camera
        [0.1, 0.0, 0.069],    # in front of the inner surface, behind the outer one
        [0.9, 0.0, 1.0],      # imageable, but outside the sensor
        [3.0, 0.0, 1.0],      # nearly grazing in air: the distortion polynomial folds it back
    ])
    proj = cam.project(X)
    assert proj.valid.tolist() == [True, False, False, False, False, False]
    assert np.isnan(proj.pixels[1:4]).all()
    assert np.isfinite(proj.pixels[4:]).all() and proj.pixels[4, 0] > 1600
    assert not cam.pinhole.in_view(cam.air_directions(X[5]))


def test_beyond_the_critical_angle():
    """With the glass on the lens (d = 0) the water-side angle is bounded by the critical angle:
    points farther off-axis cannot be imaged at all."""
    cam = RefractiveCamera(pinhole=PIN, port=FlatPort(normal=[0.0, 0.0, 1.0], interface_distance_m=0.0,
                                                       glass_thickness_m=0.01, n_glass=1.5, n_water=1.333))
    critical = np.arcsin(1.0 / 1.333)
    z = 1.0
    inside = [np.tan(critical) * (z - 0.01) * 0.999 + 0.01 * np.tan(np.arcsin(1 / 1.5)), 0.0, z]
    outside = [np.tan(critical) * (z - 0.01) * 1.001 + 0.01 * np.tan(np.arcsin(1 / 1.5)), 0.0, z]
    assert np.isfinite(cam.project(inside).pixels).all()
    assert np.isnan(cam.project(outside).pixels).all()


def test_total_internal_reflection_in_backprojection():
    """Water less dense than the housing's inside (an odd but valid set of indices): grazing pixels
    have no ray in water and are flagged, not returned as garbage."""
    wide = PinholeCamera(K=[[400.0, 0.0, 799.5], [0.0, 400.0, 599.5], [0.0, 0.0, 1.0]], image_size=(1600, 1200))
    port = FlatPort(normal=[0.0, 0.0, 1.0], interface_distance_m=0.02, glass_thickness_m=0.01,
                    n_air=1.5, n_glass=1.6, n_water=1.33)
    rays = RefractiveCamera(pinhole=wide, port=port).backproject(wide.pixel_grid(100.0))
    assert rays.valid.any() and not rays.valid.all()
    assert np.isnan(rays.directions[~rays.valid]).all()
    sin_air = np.linalg.norm(wide.backproject(wide.pixel_grid(100.0))[..., :2], axis=-1)
    np.testing.assert_array_equal(rays.valid, 1.5 * sin_air < 1.33)


def test_in_air_camera():
    cam = RefractiveCamera(pinhole=PIN, port=None)
    X = np.array([[0.1, 0.2, 2.0], [0.0, 0.0, -1.0]])
    proj = cam.project(X)
    np.testing.assert_allclose(proj.pixels[0], PIN.project(X[0]))
    assert proj.valid.tolist() == [True, False]
    rays = cam.backproject([[10.0, 20.0]])
    np.testing.assert_allclose(rays.origins, 0.0)
    assert cam.backproject([10.0, 20.0]).origins.shape == (3,)


def test_broadcasting():
    cam = RefractiveCamera(pinhole=PIN, port=FlatPort(normal=[0.0, 0.0, 1.0], interface_distance_m=0.03,
                                                       glass_thickness_m=0.01))
    assert cam.project(np.full((2, 3, 3), [0.1, 0.1, 1.0])).pixels.shape == (2, 3, 2)
    assert cam.project([0.1, 0.1, 1.0]).valid.shape == ()
    rays = cam.backproject(np.zeros((4, 5, 2)))
    assert rays.origins.shape == (4, 5, 3) and rays.valid.shape == (4, 5)
