"""Calibration planning: the predicted sigmas (planning.calibration_plan) against the scatter of repeated
calibrations of the same planned views.

For each example housing (thin_close, thick_far; 1600x1200) and the sets of
benchmarks/calibration_accuracy.py (15 underwater boards at 1-2.5 m, 40 in-air boards at 0.5-1.2 m,
both tilted up to 40 deg, chessboard 9x6 with 40 mm squares), three calibrations are planned and then
run ``--repeats`` times on the exact projections plus independent Gaussian pixel noise
(``--pixel-sigma`` px in every coordinate): the two-step one (true in-air intrinsics kept fixed), the
same with the water index estimated, and the joint one (the in-air views adjusted with the underwater
ones). Compared per parameter: the predicted 1-sigma and the sample standard deviation of the
estimates (for a port that is not tilted, whose tilt is a magnitude, the RMS of the estimated tilt
instead: the quantity the predicted tilt sigma is); and the calibration's share of the sigma of a
500 mm bar at 1, 2 and 3 m (bar_sigma_mm) against the spread of that bar's length measured from its
exact pixels with each calibrated rig (the per-orientation sample standard deviation, averaged over
the orientations, as the prediction is).

    python benchmarks/calibration_plan.py [--repeats 40] [--pixel-sigma 0.1] [--processes 2] [--results-only]

Writes benchmarks/results/calibration_plan.{md,json} and its section of docs/accuracy.md (with
``--results-only`` the results alone; ``python benchmarks/accuracy_doc.py --from-results calibration_plan``
adds the section later).
"""

import argparse
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from unittest import mock

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

import accuracy_doc
from calibration_accuracy import HOUSINGS, SETS

from uw_stereo_addon.calibration.observations import StereoView
from uw_stereo_addon.calibration.refractive import HousingFacts, calibrate_refractive
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.geometry.refractive import RefractiveCamera
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.targets import parse_target
from uw_stereo_addon.planning.calibration_plan import PlannedViews, bar_ends, bar_lengths, predict_calibration
from uw_stereo_addon.planning.pinhole import simulated_views

#: the workers' environment: one BLAS thread each (the processes share the cores; threads on top of
#: them make the small dense solves slower)
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}

NAME = "calibration_plan"
CALIBRATIONS = {"two-step": {}, "two-step, water index": {"estimate_water": True}, "joint": {"air": True}}
RANGES_M = (1.0, 2.0, 3.0)


def planned_sets() -> tuple[PlannedViews, PlannedViews, object]:
    """The underwater and in-air view sets of calibration_accuracy.SETS, and their board."""
    made = {}
    for key in ("{h}_boards", "air_boards"):
        _, _, poses, near, far, tilt, seed = SETS[key]
        made[key] = PlannedViews(poses, (near, far), float(tilt), seed)
    return made["{h}_boards"], made["air_boards"], parse_target(SETS["{h}_boards"][1])


def air_rig(rig: StereoRig) -> StereoRig:
    return StereoRig(left=RefractiveCamera(pinhole=rig.left.pinhole), right=RefractiveCamera(pinhole=rig.right.pinhole),
                     R=rig.R, T=rig.T)


def noisy(views, rng, sigma: float) -> list:
    return [StereoView(name=v.name, ids=v.ids, object_points=v.object_points,
                       left=v.left + rng.normal(0, sigma, v.left.shape),
                       right=v.right + rng.normal(0, sigma, v.right.shape)) for v in views]


def calibrate_once(housing: str, options: dict, water_views, air_views, sigma: float, seed: int, pixels) -> dict:
    """One calibration of the exact views plus noise: its parameters (d mm, tilt deg, the rest SI) and the
    bars' lengths (m) measured with it from their exact ``pixels``."""
    rig = example_rig(housing)
    rng = np.random.default_rng(seed)
    facts = tuple(HousingFacts(glass_thickness_m=c.port.glass_thickness_m, n_glass=c.port.n_glass,
                               n_water=c.port.n_water, initial_distance_m=c.port.interface_distance_m)
                  for c in (rig.left, rig.right))
    t0 = time.perf_counter()
    cal = calibrate_refractive(rig.left.pinhole, rig.right.pinhole, rig.R, rig.T, noisy(water_views, rng, sigma),
                               facts, estimate_water=options.get("estimate_water", False),
                               air_views=noisy(air_views, rng, sigma) if options.get("air") else ())
    values = {}
    for name, (value, _) in cal.parameters.items():
        if name.endswith("interface_distance_m"):
            values[name[:-2] + "_mm"] = value * 1e3
        elif not name.endswith(".normal"):
            values[name] = value
    return {"values": values, "lengths_m": bar_lengths(cal.rig, pixels).tolist(), "seconds": time.perf_counter() - t0}


def compare(plan, runs: list, truth_tilts: dict, fits: np.ndarray) -> dict:
    """Per reported parameter: predicted sigma, scatter and their ratio; the same for the bar lengths."""
    params = {}
    for name, sigma in plan.sigmas.items():
        est = np.array([r["values"][name] for r in runs])
        if name.endswith("tilt_deg") and truth_tilts[name] <= 3 * sigma:
            scatter, how = float(np.sqrt(np.mean((est - truth_tilts[name]) ** 2))), "rms"
        else:
            scatter, how = float(est.std(ddof=1)), "std"
        params[name] = {"predicted": sigma, "scatter": scatter, "ratio": scatter / sigma, "scatter_is": how}
    lengths = np.array([r["lengths_m"] for r in runs])            # (repeats, D, K)
    spread = np.where(fits, lengths.std(axis=0, ddof=1), 0.0).sum(axis=1) / fits.sum(axis=1) * 1e3
    bar = {f"{d:g}": {"predicted_mm": plan.length_sigma_mm[d], "scatter_mm": float(s),
                      "ratio": float(s / plan.length_sigma_mm[d])} for d, s in zip(RANGES_M, spread)}
    return {"parameters": params, "bar": bar}


def evaluate(housing: str, repeats: int, sigma: float, pool) -> list:
    rig = example_rig(housing)
    water, air, board = planned_sets()
    water_views = simulated_views(rig, water.poses(rig, board))
    air_views = simulated_views(air_rig(rig), air.poses(air_rig(rig), board))
    ends, fits = bar_ends(rig, 0.5, RANGES_M)
    pixels = (rig.left.project(ends).pixels, rig.right.project(rig.right_from_left(ends)).pixels)
    tilts = {f"{side}.tilt_deg": getattr(rig, side).port.tilt_deg for side in ("left", "right")}
    out = []
    for label, options in CALIBRATIONS.items():
        t0 = time.perf_counter()
        plan = predict_calibration(rig, board, water=water, air=air if options.get("air") else None,
                                   pixel_sigma=sigma, estimate_water=options.get("estimate_water", False),
                                   ranges_m=RANGES_M)
        t_plan = time.perf_counter() - t0
        jobs = [(housing, options, water_views, air_views, sigma, 100 * k + 7, pixels) for k in range(repeats)]
        runs = list(pool.map(calibrate_once, *zip(*jobs)))
        out.append({"housing": housing, "calibration": label, "repeats": repeats, "pixel_sigma_px": sigma,
                    "plan_seconds": t_plan, "calibration_seconds": float(np.mean([r["seconds"] for r in runs])),
                    **compare(plan, runs, tilts, fits)})
        print(f"{housing} {label}: done ({t_plan:.1f} s plan, {out[-1]['calibration_seconds']:.1f} s per calibration)",
              flush=True)
    return out


SHOWN = ("left.interface_distance_mm", "right.interface_distance_mm", "left.tilt_deg", "right.tilt_deg", "n_water",
         "left.fx", "left.cx", "left.cy", "rig.tx_m")


def bar_column(result: dict, key: str, digits: int) -> str:
    return " / ".join(f"{b[key]:.{digits}f}" for b in result["bar"].values())


def table(results: list) -> str:
    lines = ["| housing | calibration | parameter | predicted sigma | scatter | scatter / predicted |",
             "|---|---|---|---:|---:|---:|"]
    for r in results:
        for name in SHOWN:
            p = r["parameters"].get(name)
            if p is None:
                continue
            how = " (RMS, untilted)" if p["scatter_is"] == "rms" else ""
            lines.append(f"| {r['housing']} | {r['calibration']} | {name}{how} | {p['predicted']:.4g} "
                         f"| {p['scatter']:.4g} | {p['ratio']:.2f} |")
    lines += ["", ("| housing | calibration | 500 mm bar, calibration share at 1 / 2 / 3 m: predicted (mm) "
                   "| scatter (mm) | ratio | plan (s) | one calibration (s) |"), "|---|---|---|---|---|---:|---:|"]
    for r in results:
        lines.append(f"| {r['housing']} | {r['calibration']} | {bar_column(r, 'predicted_mm', 3)} "
                     f"| {bar_column(r, 'scatter_mm', 3)} | {bar_column(r, 'ratio', 2)} | {r['plan_seconds']:.1f} "
                     f"| {r['calibration_seconds']:.1f} |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=40, help="calibrations per planned set")
    parser.add_argument("--pixel-sigma", type=float, default=0.1, help="Gaussian noise per image coordinate (px)")
    parser.add_argument("--processes", type=int, default=2, help="calibrations run at once")
    parser.add_argument("--housings", nargs="+", default=list(HOUSINGS), choices=HOUSINGS)
    parser.add_argument("--results-only", action="store_true",
                        help="write benchmarks/results only, not docs/accuracy.md")
    args = parser.parse_args()
    spawn = multiprocessing.get_context("spawn")  # fresh workers that read ONE_THREAD when they start numpy
    with mock.patch.dict(os.environ, ONE_THREAD), ProcessPoolExecutor(args.processes, mp_context=spawn) as pool:
        results = [r for h in args.housings for r in evaluate(h, args.repeats, args.pixel_sigma, pool)]
    md = (table(results) + f"\n\n{args.repeats} calibrations per planned set with {args.pixel_sigma:g} px Gaussian "
          f"noise; measured by `python benchmarks/calibration_plan.py`.\n")
    if args.results_only:
        accuracy_doc.write_atomic(accuracy_doc.RESULTS / f"{NAME}.json", json.dumps(results, indent=1) + "\n")
        accuracy_doc.write_atomic(accuracy_doc.RESULTS / f"{NAME}.md", md)
    else:
        accuracy_doc.publish(NAME, md, results)
    print(md)


if __name__ == "__main__":
    main()
