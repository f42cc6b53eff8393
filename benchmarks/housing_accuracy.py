"""Dome-port calibration accuracy on 1600x1200 Cycles renders (issue 15's acceptance).

The example dome rig (uw_stereo_addon.geometry.examples, "dome": 50 mm acrylic domes, 7 mm thick,
decentred (1.5, -1.0, -5.0) mm on the left and (-1.5, -1.0, -5.0) on the right) photographs, rendered
by scripts/render_stereo_set.py (skipped where the folders exist in --work):

- dome_air_boards: a 9x6 chessboard (40 mm squares) in AIR with the domes on, 0.5-1.2 m;
- dome_boards: the same board underwater, 10 pairs at 1-2.5 m;
- dome_bar: a 500 mm scale bar underwater, 8 pairs at 0.8-3.5 m (the range extrapolates, as in the field).

Calibrated jointly (the default) with the in-air views through the domes in air, and with the
domes ignored in air; the decentrings against the truth (with their sigmas), and the bar from its
ends' exact projections and from refined clicks 1 px off, against the pinhole baseline (a).

    python benchmarks/dome_accuracy.py --work /tmp/uw_dome_bench [--samples 16]

Writes benchmarks/results/dome_accuracy.{md,json} and its section of docs/accuracy.md.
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
    "dome_air_boards": (False, BOARD, 30, 0.5, 1.2, 40, 1),
    "dome_boards": (True, BOARD, 10, 1.0, 2.5, 40, 2),
    "dome_bar": (True, "scalebar:500", 8, 0.8, 3.5, 30, 3),
}


def rigs() -> tuple[StereoRig, StereoRig]:
    """(the rig underwater, the same rig in air with its domes on)."""
    rig = example_rig("dome")
    return rig, rig.in_air(True, "example dome, in air")


def render_missing(work: Path, samples: int) -> None:
    work.mkdir(parents=True, exist_ok=True)
    water, air = rigs()
    files = {True: water.save_json(work / "dome_rig.json", overwrite=True),
             False: air.save_json(work / "dome_air_rig.json", overwrite=True)}
    for name, (in_water, target, poses, near, far, tilt, seed) in SETS.items():
        folder = work / name
        # a board set already rendered is kept as it is (only its images are read); the bar needs its truth
        if (folder / "ground_truth.json").is_file() or (target == BOARD and any((folder / "left").glob("*.png"))):
            continue
        subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"), "--rig", str(files[in_water]),
                        "--target", target, "--poses", str(poses), "--near", str(near), "--far", str(far),
                        "--max-tilt", str(tilt), "--seed", str(seed), "--samples", str(samples),
                        "--out", str(work / name), "--overwrite"], check=True, capture_output=True)


def evaluate(work: Path, air_housings: bool) -> dict:
    truth, _ = rigs()
    facts = tuple(HousingFacts(glass_thickness_m=c.port.glass_thickness_m, n_glass=c.port.n_glass,
                               n_water=c.port.n_water, dome_inner_radius_m=c.port.inner_radius_m)
                  for c in (truth.left, truth.right))
    outcome = calibrate_sets(read_stereo_set(work / "dome_air_boards"), read_stereo_set(work / "dome_boards"),
                             parse_target(BOARD), facts, air_housings=air_housings)
    r = outcome.refractive
    _, ends = bar_ends(work / "dome_bar")
    row = {"air_housings": air_housings, "rms_px": r.rms_px, "decentring": {},
           "pairs": {"in air": len(outcome.air_detections.stereo_views),
                     "underwater": len(outcome.water_detections.stereo_views), "bar": len(ends["exact"][0])}}
    for side in ("left", "right"):
        err = (getattr(r.rig, side).port.centre_m - getattr(truth, side).port.centre_m) * 1e3
        sig = [r.parameters[f"{side}.centre_{a}_m"][1] * 1e3 for a in "xyz"]
        row["decentring"][side] = {"error_mm": err.tolist(), "sigma_mm": sig}
    for how, (lefts, rights) in ends.items():
        for name, rig in (("refractive", r.rig), ("pinhole (a)", outcome.baseline.rig), ("true rig", truth)):
            e = length_errors_pct(rig, lefts, rights)
            row[f"{name} {how}"] = {"mean_pct": float(np.mean(e)), "mean_abs_pct": float(np.mean(np.abs(e))),
                                    "max_pct": float(np.max(np.abs(e))), "rms_pct": float(np.sqrt(np.mean(e ** 2)))}
    return row


def table(rows: list) -> str:
    lines = ["| in-air views | decentring error (mm), left; right | error / sigma (largest) | bar, exact ends: "
             "mean / max (%) | bar, refined clicks: mean / max (%) | RMS (%): refractive / pinhole (a) / true rig, "
             "refined clicks |", "|---|---|---:|---:|---:|---:|"]
    for r in rows:
        d = r["decentring"]
        text = "; ".join(", ".join(f"{v:+.2f}" for v in d[s]["error_mm"]) for s in ("left", "right"))
        worst = max(abs(e) / s for side in d.values() for e, s in zip(side["error_mm"], side["sigma_mm"]))
        ex, cl = r["refractive exact"], r["refractive clicked"]
        lines.append(f"| {'through the domes' if r['air_housings'] else 'domes ignored'} | {text} | {worst:.1f} "
                     f"| {ex['mean_pct']:+.3f} / {ex['max_pct']:.3f} | {cl['mean_pct']:+.3f} / {cl['max_pct']:.3f} "
                     f"| {cl['rms_pct']:.3f} / {r['pinhole (a) clicked']['rms_pct']:.3f} / "
                     f"{r['true rig clicked']['rms_pct']:.3f} |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", default="/tmp/uw_dome_bench", help="folder of the rendered sets (kept)")
    parser.add_argument("--samples", type=int, default=16)
    args = parser.parse_args()
    work = Path(args.work)
    render_missing(work, args.samples)
    rows = [evaluate(work, True), evaluate(work, False)]
    text = table(rows)
    pairs = rows[0]["pairs"]
    publish("dome_accuracy", text + f"\n\n1600x1200, Cycles {args.samples} samples; {pairs['in air']} in-air, "
                                    f"{pairs['underwater']} underwater and {pairs['bar']} bar pairs used; measured by "
                                    f"`python benchmarks/dome_accuracy.py`.\n", {"rows": rows})
    print(text)


if __name__ == "__main__":
    main()
