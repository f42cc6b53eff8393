"""Dense reconstruction and multi-pair model accuracy on Cycles renders with known surfaces.

- the sample project's specimen plate (800x600, sample_projects/flat_port_pair/specimens, 0.8-0.9
  m): the flat plate around the specimens, with the TRUE rig of the renders;
- the calibration benchmark's textured surface sets (1600x1200, ``--work`` of
  benchmarks/calibration_accuracy.py, 1.2-2.5 m, analytic height field): with the JOINT calibration
  of that benchmark (what a user gets) and with the true rig;
- the calibration benchmark's specimen plates (1600x1200, ``<housing>_specimens`` in ``--work``,
  1.2-1.5 m): the plate and the tops of its cones and domes, with the true rig.

Per set, for the matcher's surface alone and refined (reconstruction/refinement.py, the default):
the points' error along the surface normal (target frame z against the known surface), median of
the absolute error, the spread around each pair's own offset (median absolute deviation), the 95th
percentile, points per pair, on the specimen plates how far the surface lies above each top
(:meth:`Specimens.top_errors`: negative where the top is rounded off), the refined sigmas' honesty
(the spread of error / sigma, 1.4826 x its MAD: 1 is honest; SIGMA_SCALE was tuned on the sample
plate, the first row), and the time of a pair as a ratio to a bare cv2.StereoSGBM on the same
rectified pair measured in the same run. The multi-pair model (sfm.py,
all pairs of a set): the same error for its points in the reference pair's frame, and how far each
pair's position lands from the truth.

    python benchmarks/reconstruction.py [--work /tmp/uw_bench]

Writes benchmarks/results/reconstruction.{md,json}.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))  # accuracy_doc

from accuracy_doc import publish  # noqa: E402

from uw_stereo_addon.geometry.rig import StereoRig  # noqa: E402
from uw_stereo_addon.imaging.imagesets import load_grey, read_stereo_set  # noqa: E402
from uw_stereo_addon.imaging.specimens import Specimens, Surface  # noqa: E402
from uw_stereo_addon.reconstruction.dense import (  # noqa: E402
    disparity_search,
    reconstruct_adaptive,
    reconstruct_pair,
    vertical_residual_px,
)
from uw_stereo_addon.reconstruction.sfm import reconstruct_set  # noqa: E402
from uw_stereo_addon.rectification.correction import rectify  # noqa: E402
from uw_stereo_addon.rectification.images import StereoMaps  # noqa: E402


def surface_error(target, X: np.ndarray, sigma: np.ndarray | None = None):
    """Target-frame z of the points minus the true surface's, where the surface is known (m); with
    ``sigma`` (N,), also the sigmas of those points: (errors, sigmas)."""
    if isinstance(target, Specimens):
        w, h = target.plate_m
        free = np.all([np.hypot(X[:, 0] - x, X[:, 1] - y) > r + 0.01 for x, y, _, r in target.cones + target.domes],
                      axis=0)
        on = free & (X[:, 0] > 0.01) & (X[:, 0] < w - 0.01) & (X[:, 1] > 0.01) & (X[:, 1] < h - 0.01)
        e = X[on, 2]
    else:
        on = np.all((X[:, :2] > 0.01) & (X[:, :2] < target.size_m - 0.01), axis=1)
        e = X[on, 2] - target.height(X[on, 0], X[on, 1])
    return e if sigma is None else (e, sigma[on])


def true_points(target, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points (N, 3) m of the known surface in the left camera frame (a 60 x 60 grid; the plate's
    free area for the specimen plate)."""
    if isinstance(target, Specimens):
        w, h = target.plate_m
        u, v = (a.ravel() for a in np.meshgrid(np.linspace(0.02, w - 0.02, 60), np.linspace(0.02, h - 0.02, 60)))
        P = np.stack([u, v, np.zeros_like(u)], -1)
    else:
        u, v = (a.ravel() for a in np.meshgrid(*2 * [np.linspace(0.01, target.size_m - 0.01, 60)]))
        P = np.stack([u, v, target.height(u, v)], -1)
    return P @ R.T + t


def bare_sgbm_seconds(rectification, maps, left, right) -> float:
    import cv2

    lo, num = disparity_search(rectification)
    rl, rr = maps.remap("left", left), maps.remap("right", right)
    sgbm = cv2.StereoSGBM_create(minDisparity=lo, numDisparities=num, blockSize=5, P1=200, P2=800, disp12MaxDiff=1,
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    t0 = time.perf_counter()
    sgbm.compute(rl, rr)
    return time.perf_counter() - t0


def evaluate(folder: Path, rig: StereoRig, target, depth_range, label: str) -> list[dict]:
    """The rows of one set: the matcher alone, then refined."""
    gt = json.loads((folder / "ground_truth.json").read_text())
    rectification = rectify(rig, depth_range)
    maps = StereoMaps(rectification)
    rows = []
    for refine in (False, True):
        errors, offsets, counts, ratios, standardised, rows_apart, tops = [], [], [], [], [], [], []
        for image in gt["images"]:
            left, right = load_grey(folder / "left" / image["name"]), load_grey(folder / "right" / image["name"])
            t0 = time.perf_counter()
            if refine:  # what run and reconstruct do: rectified for the pair's own range, refined
                s, own = reconstruct_adaptive(rig, left, right, depth_range, first=(rectification, maps))
            else:  # the matcher alone, rectified for the set's range (a survey's fast path)
                s, own = reconstruct_pair(rectification, maps, left, right, refine=False), rectification
            ratios.append((time.perf_counter() - t0) / bare_sgbm_seconds(rectification, maps, left, right))
            R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
            rows_apart.append(float(np.median(vertical_residual_px(own, true_points(target, R, t)))))
            e, sigma = surface_error(target, (s.points - t) @ R, s.sigma_m)
            if isinstance(target, Specimens):
                tops.append(target.top_errors((s.points - t) @ R) * 1e3)
            errors.append(e * 1e3)
            offsets.append(float(np.median(e * 1e3)))
            counts.append(len(s.points))
            standardised.append((e / sigma)[np.isfinite(sigma)])
        allerr = np.concatenate(errors)
        spread = np.concatenate([e - np.median(e) for e in errors])
        z = np.concatenate(standardised)
        rows.append({"set": label, "refined": refine, "pairs": len(errors), "points_per_pair": float(np.mean(counts)),
                     "median_abs_mm": float(np.median(np.abs(allerr))),
                     "p95_abs_mm": float(np.percentile(np.abs(allerr), 95)), "pair_offsets_mm": offsets,
                     "spread_mad_mm": float(np.median(np.abs(spread))),
                     "sigma_honesty": float(1.4826 * np.median(np.abs(z - np.median(z)))) if len(z) else None,
                     "rows_apart_px": rows_apart,
                     "time_vs_bare_sgbm": float(np.median(ratios))})
        if tops:  # per specimen (cones, then domes): the median over the pairs that see it, and the worst
            tops = np.array(tops)
            rows[-1]["tops_median_mm"] = np.nanmedian(tops, axis=0).tolist()
            rows[-1]["tops_worst_mm"] = [float(c[np.nanargmax(np.abs(c))]) if np.isfinite(c).any() else None
                                         for c in tops.T]
    return rows


def evaluate_sfm(folder: Path, rig: StereoRig, target, depth_range, label: str) -> dict:
    """All pairs in one model (sfm.py): the points against the surface in the reference pair's
    frame (so the other pairs' pose errors count too), and the pairs' positions against the truth."""
    gt = json.loads((folder / "ground_truth.json").read_text())
    t0 = time.perf_counter()
    model = reconstruct_set(rig, read_stereo_set(folder), depth_range)
    seconds = time.perf_counter() - t0
    poses = {Path(i["name"]).stem: (np.array(i["left_from_target"]["R"]), np.array(i["left_from_target"]["t_m"]))
             for i in gt["images"]}
    R, t = poses[model.reference]
    e = surface_error(target, (model.points - t) @ R) * 1e3
    position = []
    for stem, M in model.left_from_reference.items():
        Ro, to = poses[stem]
        position.append(np.linalg.norm(M[:3, 3] - (to - Ro @ R.T @ t)) * 1e3)
    return {"set": label, "pairs": len(gt["images"]), "registered": len(model.left_from_reference),
            "points": len(model.points), "median_abs_mm": float(np.median(np.abs(e))),
            "p95_abs_mm": float(np.percentile(np.abs(e), 95)), "pair_position_error_max_mm": float(np.max(position)),
            "colmap_rms_px": model.colmap_rms_px, "seconds": seconds}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", help="the calibration benchmark's folder (renders and joint rigs)")
    args = parser.parse_args()
    sample = REPO / "sample_projects" / "flat_port_pair" / "specimens"
    truth = StereoRig.from_dict(json.loads((sample / "ground_truth.json").read_text())["rig"])
    results = evaluate(sample, truth, Specimens(), (0.6, 1.2), "sample specimen plate, 800x600, true rig")
    models = [evaluate_sfm(sample, truth, Specimens(), (0.6, 1.2), "sample specimen plate, 800x600, true rig")]
    if args.work:
        work = Path(args.work)
        for housing in ("thin_close", "thick_far"):
            folder = work / f"{housing}_scene"
            true_rig = StereoRig.from_dict(json.loads((folder / "ground_truth.json").read_text())["rig"])
            target = Surface(size_m=0.5)
            joint = work / f"{housing}_joint_rig.json"  # benchmarks/calibration_accuracy.py's, where it ran
            rigs = [("joint calibration", StereoRig.load_json(joint))] if joint.is_file() else []
            rigs.append(("true rig", true_rig))
            for name, rig in rigs:
                results += evaluate(folder, rig, target, (1.0, 3.0), f"{housing} surface, 1600x1200, {name}")
            if joint.is_file():
                models.append(evaluate_sfm(folder, rigs[0][1], target, (1.0, 3.0),
                                           f"{housing} surface, 1600x1200, joint calibration"))
            folder = work / f"{housing}_specimens"  # benchmarks/calibration_accuracy.py's: 10 poses, 1.2-1.5 m
            if (folder / "ground_truth.json").is_file():
                true_rig = StereoRig.from_dict(json.loads((folder / "ground_truth.json").read_text())["rig"])
                results += evaluate(folder, true_rig, Specimens(), (0.5, 2.0),
                                    f"{housing} specimen plate, 1600x1200, true rig")
    lines = ["| set | surface | pairs | points / pair | error median abs (mm) | 95 % (mm) | per-pair offsets (mm) "
             "| spread around the offset, MAD (mm) | sigma honesty | rows apart, median per pair (px) "
             "| time / bare SGBM |",
             "|---|---|---:|---:|---:|---:|---|---:|---:|---|---:|"]
    for r in results:
        offs = ", ".join(f"{v:+.2f}" for v in r["pair_offsets_mm"])
        honesty = f"{r['sigma_honesty']:.2f}" if r["sigma_honesty"] is not None else "-"
        apart = f"{min(r['rows_apart_px']):.3f}-{max(r['rows_apart_px']):.3f}"
        lines.append(f"| {r['set']} | {'refined' if r['refined'] else 'matcher alone'} | {r['pairs']} "
                     f"| {r['points_per_pair']:.0f} | {r['median_abs_mm']:.3f} | {r['p95_abs_mm']:.2f} | {offs} "
                     f"| {r['spread_mad_mm']:.3f} | {honesty} | {apart} | {r['time_vs_bare_sgbm']:.1f}x |")
    lines += ["", "| set (all pairs in one model) | pairs registered | points | error median abs (mm) | 95 % (mm) "
              "| pair position error, max (mm) | COLMAP RMS (px) | time (s) |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for m in models:
        lines.append(f"| {m['set']} | {m['registered']} / {m['pairs']} | {m['points']} | {m['median_abs_mm']:.2f} "
                     f"| {m['p95_abs_mm']:.2f} | {m['pair_position_error_max_mm']:.2f} | {m['colmap_rms_px']:.3f} "
                     f"| {m['seconds']:.0f} |")
    def mm(values):
        return ", ".join("-" if v is None or not np.isfinite(v) else f"{v:+.2f}" for v in values)

    lines += ["", "| set | surface | cone tops, median per cone (mm) | dome tops, median per dome (mm) "
              "| worst pair, cones then domes (mm) |", "|---|---|---|---|---|"]
    for r in results:
        if "tops_median_mm" in r:
            med, worst = r["tops_median_mm"], r["tops_worst_mm"]
            lines.append(f"| {r['set']} | {'refined' if r['refined'] else 'matcher alone'} | {mm(med[:2])} "
                         f"| {mm(med[2:])} | {mm(worst)} |")
    table = "\n".join(lines)
    md = table + "\n\nMeasured by `python benchmarks/reconstruction.py`.\n"
    publish("reconstruction", md, {"dense": results, "model": models})
    print(table)


if __name__ == "__main__":
    main()
