"""Photometric refinement of the dense surfaces (reconstruction/refinement.py), against the truth of
the sample projects' Cycles renders (the specimen plate's pose and flatness), never against the
model: every pair's surface on the plate to a tenth of a millimetre, with no per-pair offset left
(the matcher alone: up to 0.74 mm off), its sigmas honest on a set they were not tuned on, and a
housing 0.5 mm wrong in the model fails it."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.imagesets import load_grey
from uw_stereo_addon.imaging.specimens import Specimens
from uw_stereo_addon.reconstruction.dense import reconstruct_pair
from uw_stereo_addon.reconstruction.refinement import (
    MAX_SHIFT_PX,
    NORMAL_RINGS,
    _lagrange_weights,
    bends,
    refine_points,
    vertex_normals,
)
from uw_stereo_addon.rectification.correction import rectify
from uw_stereo_addon.rectification.images import StereoMaps

#: the limit of the specimens' tops on the 800x600 samples at 0.85 m (mm; a pixel there spans about
#: 0.9 mm; measured 0.17-0.74 mm, against 1.8-1.9 mm low for the cones with plane patches alone)
TOPS_MM = 0.9


def plate_errors(sample: str, rig: StereoRig | None = None, refine: bool = True) -> list:
    """Per pair of the sample's specimen set: (the surface points' height above the true plate (m),
    away from the specimens; their sigmas (m); how far the surface lies above each specimen's top
    (m, :meth:`Specimens.top_errors`)), reconstructed with ``rig`` (default: the renders')."""
    folder = REPO / "sample_projects" / sample / "specimens"
    gt = json.loads((folder / "ground_truth.json").read_text())
    rig = rig or StereoRig.from_dict(gt["rig"])
    rectification = rectify(rig, (0.6, 1.2))
    maps = StereoMaps(rectification)
    plate = Specimens()
    w, h = plate.plate_m
    out = []
    for image in gt["images"]:
        left, right = load_grey(folder / "left" / image["name"]), load_grey(folder / "right" / image["name"])
        s = reconstruct_pair(rectification, maps, left, right, refine=refine)
        R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
        X = (s.points - t) @ R  # target frame: the plate is z = 0
        free = np.all([np.hypot(X[:, 0] - x, X[:, 1] - y) > r + 0.01 for x, y, _, r in plate.cones + plate.domes],
                      axis=0)
        on = free & (X[:, 0] > 0.01) & (X[:, 0] < w - 0.01) & (X[:, 1] > 0.01) & (X[:, 1] < h - 0.01)
        out.append((X[on, 2], s.sigma_m[on], plate.top_errors(X)))
    return out


@pytest.fixture(scope="module")
def flat():
    return plate_errors("flat_port_pair")


@pytest.fixture(scope="module")
def dome():
    return plate_errors("dome_port_pair")


@pytest.mark.parametrize("which", ["flat", "dome"])
def test_every_pair_on_the_plate_to_a_tenth_of_a_millimetre(which, request):
    """Measured: flat ports 0.07-0.08 mm median, offsets -0.025 to +0.005 mm, 95 % within 0.28 mm
    (unrefined: 0.40-0.74 mm median, offsets -0.74 to +0.45 mm); domes 0.06-0.08 mm."""
    for z, sigma, _ in request.getfixturevalue(which):
        assert len(z) > 5000 and np.isfinite(sigma).mean() > 0.97  # (almost) every point refined
        assert np.median(np.abs(z)) < 0.12e-3
        assert abs(np.median(z)) < 0.05e-3  # no per-pair offset
        assert np.percentile(np.abs(z), 95) < 0.4e-3


def test_the_matcher_alone_fails_those_limits():
    """The same check on the unrefined surfaces (SGBM's pixel-locking): it must fail."""
    pairs = plate_errors("flat_port_pair", refine=False)
    assert max(abs(np.median(z)) for z, _, _ in pairs) > 0.3e-3
    assert all(np.isnan(sigma).all() for _, sigma, _ in pairs)


def test_sigmas_are_honest_on_a_set_they_were_not_tuned_on(dome):
    """SIGMA_SCALE was set on the flat sample's plate; on the dome sample the standardised errors
    (error over sigma) spread as a unit normal does: 0.8-1.25 (robust: 1.4826 x their MAD)."""
    z = np.concatenate([e[np.isfinite(s)] / s[np.isfinite(s)] for e, s, _ in dome])
    spread = 1.4826 * np.median(np.abs(z - np.median(z)))
    assert 0.8 < spread < 1.25, spread


@pytest.mark.parametrize("wrong", [{"interface_distance_m": 5e-4}, {"n_water": 0.006}],
                         ids=["ports 0.5 mm farther", "fresh water's index in sea water"])
def test_a_housing_modelled_wrong_fails_those_limits(wrong):
    """Both ports modelled 0.5 mm farther from the lenses than rendered, or the water's index 0.006
    too high: the refined plate fails the limits above (the refinement follows the model, it does
    not absorb its errors)."""
    truth = StereoRig.from_dict(json.loads((REPO / "sample_projects" / "flat_port_pair" / "specimens"
                                            / "ground_truth.json").read_text())["rig"])
    rig = truth.with_housings(lambda port: dataclasses.replace(
        port, **{k: getattr(port, k) + v for k, v in wrong.items()}))
    pairs = plate_errors("flat_port_pair", rig)
    assert any(abs(np.median(z)) >= 0.05e-3 or np.median(np.abs(z)) >= 0.12e-3 for z, _, _ in pairs)


def test_the_biquadratic_patch_follows_the_exact_projection():
    """A patch's right pixels from its nine exactly projected control points are within 1e-3 px of
    every pixel's own exact projection, for a tilted plane through the thick far ports at 1.5 m."""
    rig = example_rig("thick_far")
    half = 4
    g = np.arange(-half, half + 1, dtype=float)
    offsets = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    nodes = np.array([[u, v] for v in (-half, 0, half) for u in (-half, 0, half)], float)
    centre = np.array([[300.0, 200.0], [1200.0, 900.0]])
    normal = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])
    for q in centre:
        rays = rig.left.backproject(q + np.vstack([nodes, offsets]))
        point = rays.origins[4] + 1.5 * rays.directions[4]
        t = ((point - rays.origins) @ normal) / (rays.directions @ normal)
        X = rays.origins + t[:, None] * rays.directions
        px = rig.right.project(rig.right_from_left(X)).pixels
        interpolated = _lagrange_weights(offsets, half) @ px[:9]
        assert np.max(np.abs(interpolated - px[9:])) < 1e-3


def test_refining_a_perfect_start_stays_put_and_nothing_is_refused(flat):
    """Points already on the true surface barely move, and the refinement takes any number of points."""
    folder = REPO / "sample_projects" / "flat_port_pair" / "specimens"
    gt = json.loads((folder / "ground_truth.json").read_text())
    rig = StereoRig.from_dict(gt["rig"])
    image = gt["images"][0]
    left, right = load_grey(folder / "left" / image["name"]), load_grey(folder / "right" / image["name"])
    R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
    plate = Specimens()
    u, v = (a.ravel() for a in np.meshgrid(np.linspace(0.02, plate.plate_m[0] - 0.02, 15),
                                            np.linspace(0.02, plate.plate_m[1] - 0.02, 10)))
    free = np.all([np.hypot(u - x, v - y) > r + 0.01 for x, y, _, r in plate.cones + plate.domes], axis=0)
    X = np.stack([u[free], v[free], np.zeros(free.sum())], -1) @ R.T + t  # on the true plate, off the specimens
    q = rig.left.project(X).pixels
    fit = refine_points(rig, left, right, q, X, np.tile(-R[:, 2], (len(X), 1)))
    height = ((fit.points - t) @ R)[:, 2]
    assert fit.valid.all() and np.median(np.abs(height)) < 0.08e-3  # the image noise: 0.051 mm measured
    assert np.median(fit.shift_px) < 0.05 and np.max(fit.shift_px) < 0.3  # image noise: 16 samples a pixel
    empty = refine_points(rig, left, right, np.zeros((0, 2)), np.zeros((0, 3)))
    assert empty.points.shape == (0, 3) and empty.valid.shape == (0,)
    normals = vertex_normals(np.array([[0, 0, 1.0], [1, 0, 1], [0, 1, 1]]), np.array([[0, 1, 2]]))
    assert np.allclose(normals, [0, 0, -1])  # towards the camera


def test_specimen_tops_are_not_rounded_off(flat, dome):
    """Where the surface bends within a patch (:func:`bends`), the surface-following passes bring
    the cones' and domes' tops to what both images show: the median over the pairs, per specimen,
    within TOPS_MM of the true top on both samples (the acceptance's 0.5 mm is met on the 1600x1200
    specimen plates: benchmarks/reconstruction.py)."""
    tops = np.array([t for pairs in (flat, dome) for _, _, t in pairs])  # (pairs, specimens) m
    assert np.all(np.abs(np.nanmedian(tops, axis=0)) < TOPS_MM * 1e-3), tops * 1e3


def test_plane_patches_alone_round_the_cones_off():
    """The same tops with the plane patches only (no surface-following passes): the cones' are
    more than 1 mm low, so the check above can fail."""
    folder = REPO / "sample_projects" / "flat_port_pair" / "specimens"
    gt = json.loads((folder / "ground_truth.json").read_text())
    rig = StereoRig.from_dict(gt["rig"])
    rectification = rectify(rig, (0.6, 1.2))
    maps = StereoMaps(rectification)
    tops = []
    for image in gt["images"]:
        left, right = load_grey(folder / "left" / image["name"]), load_grey(folder / "right" / image["name"])
        s = reconstruct_pair(rectification, maps, left, right, refine=False)
        fit = refine_points(rig, left, right, s.pixels_left, s.points,
                            vertex_normals(s.points, s.faces, rings=NORMAL_RINGS))
        X = np.where((fit.valid & (fit.shift_px <= MAX_SHIFT_PX))[:, None], fit.points, s.points)
        R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
        tops.append(Specimens().top_errors((X - t) @ R))
    assert np.all(np.nanmedian(tops, axis=0)[:2] < -1e-3)


def test_bends_finds_a_cone_apex_and_no_plane():
    """On a grid of points: a tilted plane bends nowhere, whatever the normals; a cone of slope 0.8
    bends around its apex (within 5.5 nodes: its sides curve too), not beyond."""
    rows, cols = np.mgrid[0:21, 0:21]
    grid = (rows * 21 + cols).astype(np.int64)
    x, y = (cols.ravel() - 10) * 1e-3, (rows.ravel() - 10) * 1e-3  # 1 mm nodes
    sigma = np.full(x.size, 0.1e-3)
    plane = np.stack([x, y, 1.0 + 0.3 * x - 0.2 * y], -1)
    tilted = np.tile(np.array([0.2, 0.1, -1.0]) / np.linalg.norm([0.2, 0.1, -1.0]), (x.size, 1))
    assert not bends(grid, plane, tilted, sigma).any()
    cone = np.stack([x, y, 1.0 + 0.8 * np.hypot(x, y)], -1)
    bent = bends(grid, cone, np.tile([0.0, 0.0, -1.0], (x.size, 1)), sigma)
    r = np.hypot(x, y)
    assert bent[r < 5e-3].all() and not bent[(r > 5.5e-3) & (np.maximum(abs(x), abs(y)) < 8e-3)].any()
    assert not bends(grid, cone, np.tile([0.0, 0.0, -1.0], (x.size, 1)), np.full(x.size, np.nan)).any()  # no sigma
