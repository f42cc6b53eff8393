"""The exact adjustment of a survey-sized model: time and memory against the number of pairs.

A transect of P pairs of the thick far port's example rig at 800x600, looking down on a gently
undulating seabed from 1.6-2.0 m, a pair every 0.25 m along the track (each scene point is seen by
about 4 pairs); 250 scene points per square metre of seabed (about 400 in a view). The
observations are the points' exact projections (through the housings) with Gaussian noise of 0.05 px, the level of the refined pixels
(tracks.py; benchmarks/model_adjustment.py: RMS 0.04 px); the adjustment starts from poses 5 mm and
0.1 deg off and points 5 mm off, as COLMAP's are. Reported per P: observations, the adjustment's
time (one thread, as measured in the same run for every P), the peak memory numpy allocated in it
(tracemalloc), the iterations, and the worst pair's position and angle error against the truth
(pair 0 held at the truth, as a model's reference pair is). Where that error comes from: the
same adjustment started at the truth finds the optimum that the noise allows (the drift of a chain
of pairs without a loop); the fit's worst pair off that optimum, in its 1-sigmas, is what
convergence left, and the optimum's errors over its 1-sigmas say whether the sigmas are honest.

    python benchmarks/adjustment_scaling.py [--pairs 50 100 200 500]

Writes benchmarks/results/adjustment_scaling.md (and .json).
"""

import argparse
import os
import sys
import time
import tracemalloc
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402

from uw_stereo_addon.geometry.examples import example_rig  # noqa: E402
from uw_stereo_addon.reconstruction.adjustment import Observations, _project, adjust  # noqa: E402

STEP_M, DENSITY_PER_M2, NOISE_PX = 0.25, 250, 0.05


def transect(P: int, rng) -> tuple:
    """(rig, true poses (P, 4, 4) left_from_reference, points (N, 3) reference frame, Observations)."""
    rig = example_rig("thick_far").scaled(0.5)
    # world: x along the track, y across, z up; the seabed z = h(x, y); cameras look down (+z_cam = -z)
    length, width = STEP_M * (P - 1) + 3.0, 3.0
    n = int(DENSITY_PER_M2 * length * width)
    xy = np.column_stack([rng.uniform(-1.5, length - 1.5, n), rng.uniform(-width / 2, width / 2, n)])
    z = 0.05 * np.sin(xy[:, 0] * 2.1) * np.cos(xy[:, 1] * 1.7)
    world = np.column_stack([xy, z])
    cam_from_world = []
    for k in range(P):
        height = 1.8 + 0.2 * np.sin(k * 0.37)
        tilt = Rotation.from_euler("xyz", [rng.normal(0, 3), rng.normal(0, 3), rng.normal(0, 5)], degrees=True)
        R = tilt.as_matrix() @ np.diag([1.0, -1.0, -1.0])  # camera x = world x, camera z = down
        C = np.array([STEP_M * k, rng.normal(0, 0.05), height])
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, -R @ C
        cam_from_world.append(M)
    cam_from_world = np.array(cam_from_world)
    world_from_ref = np.linalg.inv(cam_from_world[0])
    poses = cam_from_world @ world_from_ref
    points = world @ np.linalg.inv(world_from_ref)[:3, :3].T + np.linalg.inv(world_from_ref)[:3, 3]
    pair, right, point, pixels = [], [], [], []
    w, h = rig.left.image_size
    for k in range(P):
        X_left = points @ poses[k, :3, :3].T + poses[k, :3, 3]
        near = np.flatnonzero((X_left[:, 2] > 0.5) & (np.abs(X_left[:, 0]) < 2.0) & (np.abs(X_left[:, 1]) < 2.0))
        px = {s: _project(rig, X_left[near], np.full(len(near), s)) for s in (False, True)}
        seen = np.ones(len(near), bool)
        for s in (False, True):
            seen &= np.all(np.isfinite(px[s]), axis=1) & (px[s][:, 0] > 8) & (px[s][:, 0] < w - 8) & \
                (px[s][:, 1] > 8) & (px[s][:, 1] < h - 8)
        for s in (False, True):
            pair.append(np.full(seen.sum(), k))
            right.append(np.full(seen.sum(), s))
            point.append(near[seen])
            pixels.append(px[s][seen] + rng.normal(0, NOISE_PX, (seen.sum(), 2)))
    obs = Observations(np.concatenate(pair), np.concatenate(right), np.concatenate(point), np.concatenate(pixels))
    used = np.unique(obs.point)
    remap = np.full(len(points), -1)
    remap[used] = np.arange(len(used))
    obs = Observations(obs.pair, obs.right, remap[obs.point], obs.pixels)
    return rig, poses, points[used], obs


def run(P: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    rig, poses, points, obs = transect(P, rng)
    start = poses.copy()
    for k in range(1, P):
        start[k, :3, :3] = Rotation.from_rotvec(rng.normal(0, np.radians(0.1) / np.sqrt(3), 3)).as_matrix() @ poses[k, :3, :3]
        start[k, :3, 3] += rng.normal(0, 5e-3 / np.sqrt(3), 3)
    start_points = points + rng.normal(0, 5e-3 / np.sqrt(3), points.shape)
    tracemalloc.start()
    t0 = time.perf_counter()
    fit = adjust(rig, obs, start, start_points)
    seconds = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # the optimum the noise allows: the same adjustment started at the truth (untimed)
    optimum = adjust(rig, obs, poses, points, iterations=500)
    centre = lambda M: -M[:3, :3].T @ M[:3, 3]  # noqa: E731
    position = [float(np.linalg.norm(centre(fit.poses[k]) - centre(poses[k])) * 1e3) for k in range(P)]
    # in the poses' translations (left_from_reference), the quantities that the sigmas are of
    sigma = [float(np.linalg.norm(optimum.pose_sigma[k, 3:])) for k in range(1, P)]
    unconverged = [float(np.linalg.norm(fit.poses[k, :3, 3] - optimum.poses[k, :3, 3])) / s
                   for k, s in zip(range(1, P), sigma)]
    z = [float(np.linalg.norm(optimum.poses[k, :3, 3] - poses[k, :3, 3])) / s for k, s in zip(range(1, P), sigma)]
    angle = [float(np.degrees(np.linalg.norm(Rotation.from_matrix(fit.poses[k, :3, :3] @ poses[k, :3, :3].T).as_rotvec())))
             for k in range(P)]
    return {"pairs": P, "points": len(points), "observations": len(obs.pair), "seconds": seconds,
            "peak_mb": peak / 2**20, "iterations": fit.iterations, "rms_px": fit.rms_px,
            "worst_position_mm": max(position), "worst_angle_deg": max(angle),
            "worst_from_optimum_sigmas": max(unconverged), "optimum_iterations": optimum.iterations,
            "optimum_error_over_sigma_rms": float(np.sqrt(np.mean(np.square(z)))),
            "track_m": STEP_M * (P - 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, nargs="+", default=[50, 100, 200, 500])
    args = ap.parse_args()
    rows = []
    for P in args.pairs:
        rows.append(run(P))
        print(rows[-1], flush=True)
    base = rows[0]
    lines = ["| pairs | track (m) | points | observations | time (s) | time / first row's | per pair (ms) | "
             "peak memory (MB) | iterations | RMS (px) | worst pair off the truth (mm / deg) | "
             "worst pair off the optimum (its 1-sigmas) | optimum off the truth over its 1-sigma (RMS; 1 if honest) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['pairs']} | {r['track_m']:.0f} | {r['points']} | {r['observations']} | {r['seconds']:.1f} | "
                     f"{r['seconds'] / base['seconds']:.1f}x | {r['seconds'] / r['pairs'] * 1e3:.0f} | "
                     f"{r['peak_mb']:.0f} | {r['iterations']} | {r['rms_px']:.3f} | "
                     f"{r['worst_position_mm']:.2f} / {r['worst_angle_deg']:.3f} | {r['worst_from_optimum_sigmas']:.2f} | "
                     f"{r['optimum_error_over_sigma_rms']:.2f} |")
    text = "\n".join(lines)
    md = text + f"\n\nMeasured by `python benchmarks/adjustment_scaling.py --pairs {' '.join(map(str, args.pairs))}`.\n"
    publish("adjustment_scaling", md, rows)
    print(text)


if __name__ == "__main__":
    main()
