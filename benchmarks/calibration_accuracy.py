"""Calibration accuracy on Cycles renders (issue 4's acceptance): boards at mid-range calibrate the
rig, a 500 mm scale bar is measured at 0.8-3.5 m (so the range extrapolates, as in the field).

For each housing (a thin port close to the lens, a thick port far from it): one in-air set of the
same cameras (boards at 0.5-1.2 m), an underwater board set (1-2.5 m) and a scale-bar set
(0.8-3.5 m), rendered at 1600x1200 by scripts/render_stereo_set.py (skipped when the folders exist
in --work). Calibrations compared: refractive joint (default), refractive two-step ([1], docs/references.md),
baseline (a) pinhole fitted underwater, baseline (b) in-air unchanged, baseline (c) self-calibration
(pycolmap) from a textured scene set (1-2.5 m) with the true baseline, and the true rig (what the
bar-end localisation alone costs). The bar's two centres are triangulated with each rig from their
exact projections (the calibration's error alone) and from "clicks" 1 px off the truth refined
onto the targets' saddle points (measurement.refine_saddle; what a user gets: detection noise added).

    python benchmarks/calibration_accuracy.py --work /tmp/uw_bench [--render]

Writes benchmarks/results/calibration_accuracy.{md,json} and calibration_accuracy.png.
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))  # accuracy_doc

from accuracy_doc import publish

from uw_stereo_addon.calibration.air import calibrate_air
from uw_stereo_addon.calibration.baselines import pinhole_underwater
from uw_stereo_addon.calibration.observations import detect_set
from uw_stereo_addon.calibration.refractive import HousingFacts, calibrate_refractive
from uw_stereo_addon.calibration.selfcal import self_calibrate
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.imaging.imagesets import load_grey, read_stereo_set
from uw_stereo_addon.imaging.targets import parse_target
from uw_stereo_addon.measurement.clicks import refine_saddle
from uw_stereo_addon.reconstruction.triangulation import triangulate_midpoint

HOUSINGS = ("thin_close", "thick_far")
SETS = {  # name: (rig, target, poses, near, far, max tilt, seed)
    "air_boards": ("air", "chessboard:9x6:40", 40, 0.5, 1.2, 40, 1),
    "{h}_boards": ("{h}", "chessboard:9x6:40", 15, 1.0, 2.5, 40, 2),
    "{h}_bar": ("{h}", "scalebar:500", 12, 0.8, 3.5, 30, 3),
    "{h}_scene": ("{h}", "surface:500", 8, 1.2, 2.5, 40, 4),  # textured, for self-calibration (c)
    "{h}_specimens": ("{h}", "specimens", 10, 0.6, 1.5, 35, 12),  # for benchmarks/measurement.py's heights
}


def render_missing(work: Path, samples: int, housings) -> None:
    for h in housings:
        for name, (rig, target, poses, near, far, tilt, seed) in SETS.items():
            folder = work / name.format(h=h)
            if (folder / "ground_truth.json").is_file():
                continue
            rig_file = work / f"{rig.format(h=h)}.json"
            example_rig(rig.format(h=h)).save_json(rig_file, overwrite=True)
            subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"), "--rig", str(rig_file),
                            "--target", target, "--poses", str(poses), "--near", str(near), "--far", str(far),
                            "--max-tilt", str(tilt), "--seed", str(seed), "--samples", str(samples),
                            "--out", str(folder), "--overwrite"], check=True, capture_output=True)


def bar_ends(folder: Path) -> tuple[list, dict]:
    """Per bar image: the depth (m) and the two target centres, left and right (px): "clicked" =
    refined (saddle point, as the main job's 'corner' mode) from 1-px-off clicks (what a user gets), "exact" = their exact projections (what the
    calibration alone costs)."""
    gt = json.loads((folder / "ground_truth.json").read_text())
    lefts, rights, depths, exact = [], [], [], ([], [])
    for image in gt["images"]:
        ends = []
        for side in ("left", "right"):
            grey = load_grey(folder / side / image["name"])
            clicks = np.array(image[f"pixels_{side}"]) + [[0.7, -0.7], [-0.7, 0.7]]
            ends.append(np.array([refine_saddle(grey, c) for c in clicks]))
        lefts.append(ends[0])
        rights.append(ends[1])
        exact[0].append(image["pixels_left"])
        exact[1].append(image["pixels_right"])
        depths.append(float(np.mean(np.array(image["points_left_m"])[:, 2])))
    return depths, {"clicked": (np.array(lefts), np.array(rights)),
                    "exact": (np.array(exact[0], dtype=float), np.array(exact[1], dtype=float))}


def length_errors_pct(rig, lefts, rights, length_m=0.5) -> np.ndarray:
    X, _ = triangulate_midpoint(rig, lefts, rights)
    return (np.linalg.norm(X[:, 1] - X[:, 0], axis=1) / length_m - 1.0) * 100


def evaluate(work: Path, housing: str) -> dict:
    target = parse_target("chessboard:9x6:40")
    truth = example_rig(housing)
    air_det = detect_set(read_stereo_set(work / "air_boards"), target)
    water_det = detect_set(read_stereo_set(work / f"{housing}_boards"), target)
    air = calibrate_air(air_det)
    facts = tuple(HousingFacts(glass_thickness_m=c.port.glass_thickness_m, n_glass=c.port.n_glass,
                               n_water=c.port.n_water) for c in (truth.left, truth.right))
    views = list(water_det.stereo_views)
    t0 = time.perf_counter()
    two_step = calibrate_refractive(air.left, air.right, air.R, air.T, views, facts)
    t_two = time.perf_counter() - t0
    t0 = time.perf_counter()
    joint = calibrate_refractive(air.left, air.right, air.R, air.T, views, facts, air_views=list(air_det.stereo_views))
    t_joint = time.perf_counter() - t0
    joint.rig.save_json(work / f"{housing}_joint_rig.json", overwrite=True)  # for benchmarks/measurement.py
    baseline = pinhole_underwater(views, water_det.image_size, air.left, air.right, n_water=facts[0].n_water)
    # the same underwater detections with the TRUE intrinsics and extrinsics: what the housing step
    # achieves on its own, free of the in-air calibration's errors
    exact_air = calibrate_refractive(truth.left.pinhole, truth.right.pinhole, truth.R, truth.T, views, facts)
    selfcal = self_calibrate(read_stereo_set(work / f"{housing}_scene"), truth.baseline_m)
    depths, ends = bar_ends(work / f"{housing}_bar")
    order = np.argsort(depths)
    rigs = {"refractive joint": joint.rig, "refractive two-step": two_step.rig,
            "pinhole underwater (a)": baseline.rig, "in air unchanged (b)": air.rig(),
            "self-calibration (c)": selfcal.rig,
            "true rig (measurement floor)": truth}
    errors = {how: {name: length_errors_pct(rig, *pixels)[order] for name, rig in rigs.items()}
              for how, pixels in ends.items()}
    ports = {}
    for name, cal in (("joint", joint), ("two-step", two_step), ("true-intrinsics", exact_air)):
        for side, cam in (("left", truth.left), ("right", truth.right)):
            d, sd = cal.parameters[f"{side}.interface_distance_m"]
            tilt, st = cal.parameters[f"{side}.tilt_deg"]
            ports[f"{name} {side}"] = {"d_error_mm": (d - cam.port.interface_distance_m) * 1e3, "d_sigma_mm": sd * 1e3,
                                       "tilt_error_deg": tilt - cam.port.tilt_deg, "tilt_sigma_deg": st}
    return {"housing": housing, "depths_m": list(np.array(depths)[order]),
            "length_error_pct": {how: {k: list(v) for k, v in e.items()} for how, e in errors.items()},
            "summary": {how: {k: {"mean_abs_pct": float(np.mean(np.abs(v))), "max_abs_pct": float(np.max(np.abs(v))),
                                  "rms_pct": float(np.sqrt(np.mean(v**2)))} for k, v in e.items()}
                        for how, e in errors.items()},
            "ports": ports, "rms_px": {"joint": joint.rms_px, "two-step": two_step.rms_px,
                                       "in air": air.rms_stereo_px, "pinhole (a)": baseline.rms_stereo_px},
            "adjustment_seconds": {"joint": t_joint, "two-step": t_two},
            "views": {"in air": len(air_det.stereo_views), "underwater": len(views), "bar": len(depths)}}


#: the calibrations drawn by :func:`plot` (the others are off its scale: their RMS is written instead)
PLOTTED = {"refractive joint": ("C2", "o"), "refractive two-step": ("C1", "s"), "pinhole underwater (a)": ("C3", "^")}


def plot(results: list, path: Path) -> Path:
    """Length error of the 500 mm bar (%, exact ends: the calibration's error alone) against its
    distance (m), one panel per housing, one line per calibration in :data:`PLOTTED`; the distances of
    the underwater calibration boards shaded; the RMS (%) of the calibrations off the scale noted.
    ``results``: the dicts of :func:`evaluate` (as saved in calibration_accuracy.json). Overwrites
    ``path``; returns it."""
    from uw_stereo_addon.io.figures import figure, save_figure

    near, far = SETS["{h}_boards"][3:5]
    fig = figure(6.5, 3.2 * len(results) + 0.4)
    axes = np.atleast_1d(fig.subplots(len(results), 1, sharex=True))
    for ax, r in zip(axes, results):
        errors, summary = r["length_error_pct"]["exact"], r["summary"]["exact"]
        ax.axvspan(near, far, color="0.92", label=f"calibration boards ({near:g}-{far:g} m)")
        ax.axhline(0, color="0.4", linewidth=0.8)
        for name, (colour, marker) in PLOTTED.items():
            ax.plot(r["depths_m"], errors[name], marker=marker, color=colour, markersize=4, linewidth=0.8,
                    label=f"{name}: RMS {summary[name]['rms_pct']:.3f} %")
        off = [f"{k}: RMS {v['rms_pct']:.2f} %" for k, v in summary.items() if k not in PLOTTED and "true rig" not in k]
        ax.set_title(f"{r['housing']} housing" + (f" (off scale: {'; '.join(off)})" if off else ""), fontsize=8)
        ax.set_ylabel("length error (%)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("distance of the bar (m, mean depth of its ends)")
    fig.suptitle("500 mm scale bar: length error against distance (exact bar ends)", fontsize=10)
    return save_figure(fig, path, overwrite=True)


def render_arguments(description: str) -> argparse.ArgumentParser:
    """The arguments of the benchmarks that render their sets: --work, --render, --samples, --housings."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--work", required=True, help="folder for the rendered sets (reused when present)")
    parser.add_argument("--render", action="store_true", help="render the sets that are missing")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--housings", nargs="+", default=list(HOUSINGS), choices=HOUSINGS)
    return parser


def main():
    args = render_arguments(__doc__.split("\n\n")[0]).parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if args.render:
        render_missing(work, args.samples, args.housings)
    results = [evaluate(work, h) for h in args.housings]
    lines = [("| housing | calibration | exact ends: mean abs (%) | max (%) | RMS (%) | RMS vs joint "
             "| clicked ends: mean abs (%) | max (%) | RMS (%) |"), "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        ref = r["summary"]["exact"]["refractive joint"]["rms_pct"]
        for k, s in r["summary"]["exact"].items():
            c = r["summary"]["clicked"][k]
            lines.append(f"| {r['housing']} | {k} | {s['mean_abs_pct']:.3f} | {s['max_abs_pct']:.3f} "
                         f"| {s['rms_pct']:.3f} | {s['rms_pct'] / ref:.1f}x | {c['mean_abs_pct']:.3f} "
                         f"| {c['max_abs_pct']:.3f} | {c['rms_pct']:.3f} |")
    lines += ["", "| housing | adjustment | port | d error (mm) | sigma d (mm) | tilt error (deg) | sigma tilt (deg) |",
              "|---|---|---|---:|---:|---:|---:|"]
    for r in results:
        for k, p in r["ports"].items():
            how, side = k.split(" ")
            lines.append(f"| {r['housing']} | {how} | {side} | {p['d_error_mm']:+.2f} | {p['d_sigma_mm']:.2f} "
                         f"| {p['tilt_error_deg']:+.3f} | {p['tilt_sigma_deg']:.3f} |")
    lines += ["", "| housing | RMS joint / two-step / in air / pinhole (a) (px) | adjustment joint / two-step (s) | views air / water / bar |",
              "|---|---|---|---|"]
    for r in results:
        q, t, v = r["rms_px"], r["adjustment_seconds"], r["views"]
        lines.append(f"| {r['housing']} | {q['joint']:.3f} / {q['two-step']:.3f} / {q['in air']:.3f} / "
                     f"{q['pinhole (a)']:.3f} | {t['joint']:.1f} / {t['two-step']:.1f} "
                     f"| {v['in air']} / {v['underwater']} / {v['bar']} |")
    table = "\n".join(lines)
    md = (table + "\n\nMeasured by `python benchmarks/calibration_accuracy.py` on 1600x1200 Cycles renders "
          "(16 samples).\n")
    out = publish("calibration_accuracy", md, results)
    plot(results, out / "calibration_accuracy.png")
    print(table)


if __name__ == "__main__":
    main()
