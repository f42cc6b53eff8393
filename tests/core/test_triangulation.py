"""Midpoint triangulation with the exact refractive rays recovers the points that were projected."""

import numpy as np

from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.reconstruction.triangulation import triangulate_midpoint


def test_exact_projections_triangulate_back(rng):
    for housing in ("thin_close", "tilted", "air"):
        rig = example_rig(housing)
        X = rng.uniform([-0.4, -0.3, 0.6], [0.4, 0.3, 4.0], (500, 3))
        left = rig.left.project(X).pixels
        right = rig.right.project(rig.right_from_left(X)).pixels
        points, gap = triangulate_midpoint(rig, left, right)
        np.testing.assert_allclose(points, X, atol=1e-9)
        assert gap.max() < 1e-9


def test_pinhole_model_underwater_is_wrong(rng):
    """The same pixels triangulated as if the cameras were in air land far from the truth."""
    rig = example_rig("thick_far")
    air = example_rig("air")
    X = rng.uniform([-0.3, -0.2, 1.0], [0.3, 0.2, 3.0], (100, 3))
    left, right = rig.left.project(X).pixels, rig.right.project(rig.right_from_left(X)).pixels
    wrong, _ = triangulate_midpoint(air, left, right)
    assert np.median(np.abs(wrong[:, 2] - X[:, 2]) / X[:, 2]) > 0.05


def test_per_point_pixel_sigmas_scale_each_covariance():
    """One pixel sigma per point: each point's covariance scales with its own sigma squared; a list
    of the wrong length is a clear shape error."""
    import pytest

    from uw_stereo_addon.errors import ShapeError
    from uw_stereo_addon.reconstruction.triangulation import triangulate

    rig = example_rig("thin_close")
    X = np.array([[0.1, 0.05, 1.5], [-0.2, 0.1, 2.5]])
    pl = rig.left.project(X).pixels
    pr = rig.right.project(rig.right_from_left(X)).pixels
    one = triangulate(rig, pl, pr, pixel_sigma=1.0).covariance
    each = triangulate(rig, pl, pr, pixel_sigma=np.array([0.1, 0.5])).covariance
    assert np.allclose(each[0], one[0] * 0.01) and np.allclose(each[1], one[1] * 0.25)
    with pytest.raises(ShapeError, match="one per point"):
        triangulate(rig, pl, pr, pixel_sigma=np.array([0.1, 0.2, 0.3]))
