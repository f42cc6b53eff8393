"""The exact adjustment of a multi-pair model on a simulated transect (exact projections through the
thick far port, the truth known): without noise it returns the true poses from poses 5 mm and
0.2 deg off; with 0.05 px noise every pose lies within 4 of its stated sigmas of the truth; its
sparse pose system is the dense Schur complement, and the implicit one (conjugate gradients) gives
the same results."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.reconstruction.adjustment import Observations, _PoseSystem, _project, adjust

PAIRS, STEP_M = 8, 0.25


def transect(rng, noise_px: float):
    """(rig, true poses left_from_reference, points in the reference frame, Observations)."""
    rig = example_rig("thick_far").scaled(0.5)
    xy = np.column_stack([rng.uniform(-1.2, STEP_M * PAIRS + 1.2, 3000), rng.uniform(-1.2, 1.2, 3000)])
    world = np.column_stack([xy, 0.05 * np.sin(2 * xy[:, 0]) * np.cos(1.5 * xy[:, 1])])
    cam_from_world = []
    for k in range(PAIRS):
        R = Rotation.from_euler("xyz", rng.normal(0, 3, 3), degrees=True).as_matrix() @ np.diag([1.0, -1.0, -1.0])
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, -R @ np.array([STEP_M * k, rng.normal(0, 0.05), 1.8])
        cam_from_world.append(M)
    ref_from_world = cam_from_world[0]
    poses = np.array([M @ np.linalg.inv(ref_from_world) for M in cam_from_world])
    points = world @ ref_from_world[:3, :3].T + ref_from_world[:3, 3]
    w, h = rig.left.image_size
    pair, right, point, pixels = [], [], [], []
    for k in range(PAIRS):
        X = points @ poses[k, :3, :3].T + poses[k, :3, 3]
        px = [_project(rig, X, np.full(len(X), s)) for s in (False, True)]
        seen = np.all([np.all(np.isfinite(p), axis=1) & (p[:, 0] > 5) & (p[:, 0] < w - 5) & (p[:, 1] > 5)
                       & (p[:, 1] < h - 5) for p in px], axis=0)
        for s in (False, True):
            pair.append(np.full(seen.sum(), k))
            right.append(np.full(seen.sum(), s))
            point.append(np.flatnonzero(seen))
            pixels.append(px[s][seen] + rng.normal(0, noise_px, (seen.sum(), 2)))
    obs = Observations(*(np.concatenate(v) for v in (pair, right, point, pixels)))
    used = np.unique(obs.point)
    index = np.full(len(points), -1)
    index[used] = np.arange(len(used))
    return rig, poses, points[used], Observations(obs.pair, obs.right, index[obs.point], obs.pixels)


def perturbed(rng, poses, points):
    start = poses.copy()
    for k in range(1, len(poses)):
        start[k, :3, :3] = Rotation.from_rotvec(rng.normal(0, np.radians(0.2), 3)).as_matrix() @ poses[k, :3, :3]
        start[k, :3, 3] += rng.normal(0, 5e-3, 3)
    return start, points + rng.normal(0, 5e-3, points.shape)


def errors(fit, poses):
    """Each pose's rotation (rad) and translation (m) error, as the sigmas are given (P, 6)."""
    rot = [Rotation.from_matrix(f[:3, :3] @ p[:3, :3].T).as_rotvec() for f, p in zip(fit.poses, poses)]
    return np.column_stack([rot, fit.poses[:, :3, 3] - poses[:, :3, 3]])


def test_without_noise_the_true_poses_come_back():
    rng = np.random.default_rng(1)
    rig, poses, points, obs = transect(rng, 0.0)
    fit = adjust(rig, obs, *perturbed(rng, poses, points))
    e = errors(fit, poses)
    assert np.abs(e[:, 3:]).max() < 1e-6 and np.abs(e[:, :3]).max() < 1e-7 and fit.rms_px < 1e-4


def test_with_noise_each_pose_is_within_its_sigmas():
    rng = np.random.default_rng(2)
    rig, poses, points, obs = transect(rng, 0.05)
    fit = adjust(rig, obs, *perturbed(rng, poses, points))
    z = errors(fit, poses)[1:] / fit.pose_sigma[1:]
    # the poses' errors are correlated (one transect's drift), so their spread over one transect is
    # not a sample of independent ones: over seeds 2-7 the largest |z| was 1.3-2.9, the RMS 0.5-1.6
    assert np.abs(z).max() < 4 and np.sqrt(np.mean(z**2)) > 0.3
    dof = 1 - (3 * len(fit.points) + 6 * (PAIRS - 1)) / (2 * len(obs.pair))
    assert fit.rms_px == pytest.approx(0.05 * np.sqrt(2 * dof), rel=0.1)  # 2-D errors of 0.05 px per axis


def test_the_sparse_pose_system_is_the_dense_schur_complement():
    rng = np.random.default_rng(3)
    P, keep = 5, np.array([1, 2, 4])
    first, second = rng.integers(0, P, 40), rng.integers(0, P, 40)
    terms, diagonal = rng.normal(size=(40, 6, 6)), rng.normal(size=(P, 6, 6))
    dense = np.zeros((P, P, 6, 6))
    np.add.at(dense, (first, second), terms)
    dense[np.arange(P), np.arange(P)] += diagonal
    expected = dense[np.ix_(keep, keep)].transpose(0, 2, 1, 3).reshape(18, 18)
    assert np.allclose(_PoseSystem(P, first, second, keep).matrix(lambda k: terms[k], diagonal).toarray(), expected)


def test_the_implicit_system_gives_the_explicit_ones_results(monkeypatch):
    """Beyond EXPLICIT_TERMS (points seen by very many pairs: a stationary rig) the reduced system is
    solved by conjugate gradients without being formed, and its sigmas from one dense formation:
    the same poses, points and sigmas as the sparse explicit system's."""
    import uw_stereo_addon.reconstruction.adjustment as adjustment

    rng = np.random.default_rng(4)
    rig, poses, points, obs = transect(rng, 0.05)
    start = perturbed(rng, poses, points)
    explicit = adjust(rig, obs, *start)
    monkeypatch.setattr(adjustment, "EXPLICIT_TERMS", 0)
    monkeypatch.setattr(adjustment, "TERMS_AT_ONCE", 500)  # several chunks of points
    implicit = adjust(rig, obs, *start)
    assert np.abs(implicit.poses - explicit.poses).max() < 1e-9
    assert np.abs(implicit.points - explicit.points).max() < 1e-8
    assert np.allclose(implicit.pose_sigma, explicit.pose_sigma, rtol=1e-6, atol=1e-12)
