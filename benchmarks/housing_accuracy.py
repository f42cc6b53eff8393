"""Calibration accuracy of an example housing on 1600x1200 Cycles renders, the in-air views taken
with the housings on (issue 15's acceptance).

The example rig ``--housing`` (uw_stereo_addon.geometry.examples: "dome", 50 mm acrylic domes 7 mm
thick decentred (+-1.5, -1.0, -5.0) mm; "thick_far", 20 mm glass 70 mm from the lens, the far flat
port) photographs, rendered by scripts/render_stereo_set.py (skipped where the folders exist in
--work):

- <housing>_air_boards: a 9x6 chessboard (40 mm squares) in AIR with the housings on, 0.5-1.2 m;
- <housing>_boards: the same board underwater, 10 pairs at 1-2.5 m;
- <housing>_bar: a 500 mm scale bar underwater, 8 pairs at 0.8-3.5 m (the range extrapolates, as in
  the field).

Calibrated jointly (the default) with the in-air views through the housings in air, and with the
housings ignored in air; the housing parameters against the truth (a dome's decentring, a flat
port's distance and tilt, with their sigmas), and the bar from its ends' exact projections and from
refined clicks 1 px off, against the pinhole baseline (a) and the true rig.

    python benchmarks/housing_accuracy.py --housing dome --work /tmp/uw_housing_bench [--samples 16]

Writes benchmarks/results/<housing>_accuracy.{md,json} and its section of docs/accuracy.md.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402
from calibration_accuracy import bar_ends, length_errors_pct  # noqa: E402

from uw_stereo_addon.calibration.pipeline import calibrate_sets  # noqa: E402
from uw_stereo_addon.calibration.refractive import HousingFacts  # noqa: E402
from uw_stereo_addon.geometry.examples import example_rig  # noqa: E402
from uw_stereo_addon.geometry.rig import StereoRig  # noqa: E402
from uw_stereo_addon.imaging.imagesets import read_stereo_set  # noqa: E402
from uw_stereo_addon.imaging.targets import parse_target  # noqa: E402

BOARD = "chessboard:9x6:40"
SETS = {  # name: (in water, target, poses, near m, far m, max tilt deg, seed)
    "air_boards": (False, BOARD, 30, 0.5, 1.2, 40, 1),
    "boards": (True, BOARD, 10, 1.0, 2.5, 40, 2),
    "bar": (True, "scalebar:500", 8, 0.8, 3.5, 30, 3),
}


def rigs(housing: str) -> tuple[StereoRig, StereoRig]:
    """(the rig underwater, the same rig in air with its housings on)."""
    rig = example_rig(housing)
    return rig, rig.in_air(True, f"example {housing}, in air")


def render_missing(work: Path, housing: str, samples: int) -> None:
    work.mkdir(parents=True, exist_ok=True)
    water, air = rigs(housing)
    files = {True: water.save_json(work / f"{housing}_rig.json", overwrite=True),
             False: air.save_json(work / f"{housing}_air_rig.json", overwrite=True)}
    for name, (in_water, target, poses, near, far, tilt, seed) in SETS.items():
        folder = work / f"{housing}_{name}"
        # a board set already rendered is kept as it is (only its images are read); the bar needs its truth
        if (folder / "ground_truth.json").is_file() or (target == BOARD and any((folder / "left").glob("*.png"))):
            continue
        subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"), "--rig", str(files[in_water]),
                        "--target", target, "--poses", str(poses), "--near", str(near), "--far", str(far),
                        "--max-tilt", str(tilt), "--seed", str(seed), "--samples", str(samples),
                        "--out", str(folder), "--overwrite"], check=True, capture_output=True)


def housing_errors(rig: StereoRig, truth: StereoRig, parameters: dict) -> dict:
    """side -> [(what, error, sigma)]: a dome's centre (mm), a flat port's distance (mm) and tilt (deg)."""
    errors = {}
    for side in ("left", "right"):
        est, true = getattr(rig, side).port, getattr(truth, side).port
        if est.kind == "dome":
            sig = [parameters[f"{side}.centre_{a}_m"][1] * 1e3 for a in "xyz"]
            errors[side] = [(f"centre {a} (mm)", float(e), s)
                            for a, e, s in zip("xyz", (est.centre_m - true.centre_m) * 1e3, sig)]
        else:
            errors[side] = [("d (mm)", (est.interface_distance_m - true.interface_distance_m) * 1e3,
                             parameters[f"{side}.interface_distance_m"][1] * 1e3),
                            ("tilt (deg)", est.tilt_deg - true.tilt_deg, parameters[f"{side}.tilt_deg"][1])]
    return errors


def evaluate(work: Path, housing: str, air_housings: bool) -> dict:
    truth, _ = rigs(housing)
    facts = tuple(HousingFacts(glass_thickness_m=c.port.glass_thickness_m, n_glass=c.port.n_glass,
                               n_water=c.port.n_water,
                               dome_inner_radius_m=c.port.inner_radius_m if c.port.kind == "dome" else None)
                  for c in (truth.left, truth.right))
    outcome = calibrate_sets(read_stereo_set(work / f"{housing}_air_boards"),
                             read_stereo_set(work / f"{housing}_boards"), parse_target(BOARD), facts,
                             air_housings=air_housings)
    r = outcome.refractive
    _, ends = bar_ends(work / f"{housing}_bar")
    row = {"air_housings": air_housings, "rms_px": r.rms_px, "housing": housing_errors(r.rig, truth, r.parameters),
           "pairs": {"in air": len(outcome.air_detections.stereo_views),
                     "underwater": len(outcome.water_detections.stereo_views), "bar": len(ends["exact"][0])}}
    for how, (lefts, rights) in ends.items():
        for name, rig in (("refractive", r.rig), ("pinhole (a)", outcome.baseline.rig), ("true rig", truth)):
            e = length_errors_pct(rig, lefts, rights)
            row[f"{name} {how}"] = {"mean_pct": float(np.mean(e)), "mean_abs_pct": float(np.mean(np.abs(e))),
                                    "max_pct": float(np.max(np.abs(e))), "rms_pct": float(np.sqrt(np.mean(e ** 2)))}
    return row


def table(rows: list) -> str:
    what = ", ".join(w for w, _, _ in rows[0]["housing"]["left"])
    lines = [f"| in-air views | housing error: {what}; left / right | error / sigma (largest) | bar, exact ends: "
             "mean / max (%) | bar, refined clicks: mean / max (%) | RMS (%): refractive / pinhole (a) / true rig, "
             "refined clicks |", "|---|---|---:|---:|---:|---:|"]
    for r in rows:
        h = r["housing"]
        text = " / ".join(", ".join(f"{e:+.2f}" for _, e, _ in h[s]) for s in ("left", "right"))
        worst = max(abs(e) / s for side in h.values() for _, e, s in side)
        ex, cl = r["refractive exact"], r["refractive clicked"]
        lines.append(f"| {'through the housings' if r['air_housings'] else 'housings ignored'} | {text} | {worst:.1f} "
                     f"| {ex['mean_pct']:+.3f} / {ex['max_pct']:.3f} | {cl['mean_pct']:+.3f} / {cl['max_pct']:.3f} "
                     f"| {cl['rms_pct']:.3f} / {r['pinhole (a) clicked']['rms_pct']:.3f} / "
                     f"{r['true rig clicked']['rms_pct']:.3f} |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--housing", default="dome", choices=["dome", "thick_far"])
    parser.add_argument("--work", default="/tmp/uw_housing_bench", help="folder of the rendered sets (kept)")
    parser.add_argument("--samples", type=int, default=16)
    args = parser.parse_args()
    work = Path(args.work)
    render_missing(work, args.housing, args.samples)
    rows = [evaluate(work, args.housing, True), evaluate(work, args.housing, False)]
    text = table(rows)
    pairs = rows[0]["pairs"]
    publish(f"{args.housing}_accuracy",
            text + f"\n\n1600x1200, Cycles {args.samples} samples; {pairs['in air']} in-air, {pairs['underwater']} "
                   f"underwater and {pairs['bar']} bar pairs used; measured by "
                   f"`python benchmarks/housing_accuracy.py --housing {args.housing}`.\n", {"rows": rows})
    print(text)


if __name__ == "__main__":
    main()
