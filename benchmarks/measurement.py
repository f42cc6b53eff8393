"""Measurement accuracy and honesty of the reported sigma (issue 6's acceptance).

Uses the renders and the joint calibrations of benchmarks/calibration_accuracy.py (run it first with
the same --work): for each housing, the rig calibrated from the renders (with its parameter
covariance) measures

- the 500 mm scale bar in every rendered pose (0.8-3.5 m): its ends clicked 1 px off and refined with
  their saddle points (measurement.refine_saddle) in the ORIGINAL images, triangulated exactly; the error against 500 mm, the
  reported sigma (clicks at ``--bar-sigma`` px, by default the refined ends' own RMS offset from their
  exact projections, plus the calibration covariance), and the spread of
  the standardised errors error / sigma (near 1 when the sigma is honest);
- specimen heights (seed 002's plate: cones 25 mm, domes 25 / 35 / 40 mm) in 40 plate poses at
  0.6-1.5 m drawn by the renders' pose sampler: apex and 8 points on the plate's border "clicked"
  at their exact projections through the TRUE rig plus Gaussian click noise (``--click-sigma``),
  the height of each apex above the plane through the border points.

    python benchmarks/measurement.py --work /tmp/uw_bench

Writes benchmarks/results/measurement.{md,json}.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from calibration_accuracy import HOUSINGS, bar_ends  # noqa: E402
from uw_stereo_addon.measurement import measure_height, measure_polyline  # noqa: E402
from uw_stereo_addon.rig import StereoRig  # noqa: E402
from uw_stereo_addon.synthetic import sample_poses  # noqa: E402
from uw_stereo_addon.targets import Specimens  # noqa: E402

BINS_M = ((0.8, 1.5), (1.5, 2.5), (2.5, 3.6))


def bar(work: Path, housing: str, rig: StereoRig, pixel_sigma: float | None) -> dict:
    depths, ends = bar_ends(work / f"{housing}_bar")
    lefts, rights = ends["clicked"]
    # the click noise: given, or that of the refined clicks against the exact projections (what a
    # user would find by clicking targets of known position, e.g. the calibration board's corners)
    offsets = np.concatenate([(lefts - ends["exact"][0]).ravel(), (rights - ends["exact"][1]).ravel()])
    pixel_sigma = pixel_sigma or float(np.sqrt(np.mean(offsets**2)))
    rows = []
    for depth, l, r in zip(depths, lefts, rights):
        m = measure_polyline(rig, l, r, pixel_sigma=pixel_sigma)
        rows.append((depth, (m.length_m - 0.5) * 1e3, m.sigma_m * 1e3, (m.sigma_calibration_m or 0.0) * 1e3))
    d, err, sig, sig_cal = (np.array(v) for v in zip(*sorted(rows)))
    z = err / sig
    return {"pixel_sigma_px": pixel_sigma, "depth_m": d.tolist(), "error_mm": err.tolist(), "sigma_mm": sig.tolist(),
            "sigma_calibration_mm": sig_cal.tolist(), "z": z.tolist(),
            "mean_abs_pct": float(np.mean(np.abs(err)) / 5), "max_abs_pct": float(np.max(np.abs(err)) / 5),
            "z_spread": float(np.sqrt(np.mean(z**2))),
            "bins": {f"{a:g}-{b:g} m": [float(np.mean(np.abs(err[(d >= a) & (d < b)])) / 5),
                                        float(np.max(np.abs(err[(d >= a) & (d < b)])) / 5),
                                        float(np.mean(sig[(d >= a) & (d < b)]) / 5)]
                     for a, b in BINS_M if np.any((d >= a) & (d < b))}}


def specimens(housing: str, truth: StereoRig, rig: StereoRig, click_sigma: float, poses: int = 40) -> dict:
    target = Specimens()
    w, h = target.plate_m
    border = np.array([[x, y, 0.0] for x, y in ((0.02, 0.02), (w / 2, 0.02), (w - 0.02, 0.02), (w - 0.02, h / 2),
                                                (w - 0.02, h - 0.02), (w / 2, h - 0.02), (0.02, h - 0.02),
                                                (0.02, h / 2))])
    rng = np.random.default_rng(7)
    errors, sigmas, heights = [], [], []
    for pose in sample_poses(truth, target.outline, poses, depth_range_m=(0.6, 1.5), max_tilt_deg=35, seed=11):
        apexes = target.points[:len(target.heights_m)]
        for apex, true_h in zip(apexes, target.heights_m):
            X = pose.apply(np.vstack([apex, border]))
            pl = truth.left.project(X).pixels + rng.normal(0, click_sigma, (len(X), 2))
            pr = truth.right.project(truth.right_from_left(X)).pixels + rng.normal(0, click_sigma, (len(X), 2))
            m = measure_height(rig, pl, pr, pixel_sigma=click_sigma)
            errors.append((m.height_m - true_h) * 1e3)
            sigmas.append(m.sigma_m * 1e3)
            heights.append(true_h * 1e3)
    e, s = np.array(errors), np.array(sigmas)
    return {"click_sigma_px": click_sigma, "heights": len(e), "mean_abs_mm": float(np.mean(np.abs(e))),
            "max_abs_mm": float(np.max(np.abs(e))), "rms_mm": float(np.sqrt(np.mean(e**2))),
            "mean_sigma_mm": float(np.mean(s)), "z_spread": float(np.sqrt(np.mean((e / s) ** 2))),
            "within_0.5mm_pct": float(np.mean(np.abs(e) <= 0.5) * 100)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", required=True, help="the calibration benchmark's folder (renders and rigs)")
    parser.add_argument("--bar-sigma", type=float,
                        help="pixel sigma of a refined bar-end click (px; default: the RMS of the refined ends "
                             "against their exact projections)")
    parser.add_argument("--click-sigma", type=float, nargs="+", default=[0.05, 0.1, 0.3],
                        help="specimen click noise (px)")
    parser.add_argument("--housings", nargs="+", default=list(HOUSINGS), choices=HOUSINGS)
    args = parser.parse_args()
    work = Path(args.work)
    results = []
    for housing in args.housings:
        rig = StereoRig.load_json(work / f"{housing}_joint_rig.json")
        truth = StereoRig.from_dict(json.loads((work / f"{housing}_bar" / "ground_truth.json").read_text())["rig"])
        results.append({"housing": housing, "bar": bar(work, housing, rig, args.bar_sigma),
                        "specimens": [specimens(housing, truth, rig, s) for s in args.click_sigma]})
    lines = ["| housing | click sigma (px) | 500 mm bar: mean abs / max error (%) | by distance: mean abs / max / "
             "mean sigma (%) | error / sigma spread (1 = honest) |", "|---|---:|---|---|---:|"]
    for r in results:
        b = r["bar"]
        bins = ", ".join(f"{k}: {v[0]:.3f} / {v[1]:.3f} / {v[2]:.3f}" for k, v in b["bins"].items())
        lines.append(f"| {r['housing']} | {b['pixel_sigma_px']:.3f} | {b['mean_abs_pct']:.3f} / {b['max_abs_pct']:.3f} "
                     f"| {bins} | {b['z_spread']:.2f} |")
    lines += ["", "| housing | click noise (px) | specimen heights | error mean abs / max / RMS (mm) | within 0.5 mm "
              "| mean sigma (mm) | error / sigma spread |", "|---|---:|---:|---|---:|---:|---:|"]
    for r in results:
        for s in r["specimens"]:
            lines.append(f"| {r['housing']} | {s['click_sigma_px']:g} | {s['heights']} | {s['mean_abs_mm']:.3f} / "
                         f"{s['max_abs_mm']:.3f} / {s['rms_mm']:.3f} | {s['within_0.5mm_pct']:.0f} % "
                         f"| {s['mean_sigma_mm']:.3f} | {s['z_spread']:.2f} |")
    table = "\n".join(lines)
    out = REPO / "benchmarks" / "results"
    (out / "measurement.json").write_text(json.dumps(results, indent=1) + "\n")
    (out / "measurement.md").write_text(table + "\n\nMeasured by `python benchmarks/measurement.py` with the joint "
                                        "calibrations of benchmarks/calibration_accuracy.py (1600x1200 renders).\n")
    print(table)


if __name__ == "__main__":
    main()
