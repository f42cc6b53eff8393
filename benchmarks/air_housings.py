"""In-air calibration images taken WITH the housings on (issue 15): modelled exactly, or ignored.

For the two sample projects (800x600 Cycles renders, their truth known):

- flat_port_pair: its underwater board and bar sets, and an in-air board set rendered here through
  the same flat ports with air outside (the poses of the sample's own in-air set; cached in --work);
  the sample's own in-air set (no housings) is the control;
- dome_port_pair: its sets as they are (its in-air images are taken through the domes).

Each is calibrated jointly (the default) with the in-air views modelled through the housings in
air (``air_housings``), and as if they had been taken without housings (the habit this checks).
Reported: the housing parameters against the truth, and the 500 mm bar of the bar set triangulated
from its ends' exact projections (the calibration's error alone) and from refined clicks 1 px off
(what a user gets), as % of its length; the pinhole baseline (a) beside them.

    python benchmarks/air_housings.py [--work /tmp/uw_air_housings] [--samples 16]

Writes benchmarks/results/air_housings.{md,json} and its section of docs/accuracy.md.
"""

from __future__ import annotations

import argparse
import json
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
from uw_stereo_addon.geometry.rig import StereoRig  # noqa: E402
from uw_stereo_addon.imaging.imagesets import read_stereo_set  # noqa: E402
from uw_stereo_addon.imaging.targets import parse_target  # noqa: E402
from uw_stereo_addon.project.config import load_project  # noqa: E402

SAMPLES = REPO / "sample_projects"


def render_flat_air_through_housings(work: Path, samples: int) -> Path:
    """The flat sample's in-air board poses rendered through its housings with air outside."""
    out = work / "flat_air_housings"
    if (out / "ground_truth.json").is_file():
        return out
    truth = StereoRig.from_dict(json.loads((SAMPLES / "flat_port_pair" / "truth.json").read_text())["rig"])
    in_air = truth.in_air(True, "flat_port_pair in air, housings on")
    work.mkdir(parents=True, exist_ok=True)
    rig_file = in_air.save_json(work / "flat_air_housings_rig.json", overwrite=True)
    # the poses of the sample's own air set (scripts/make_sample.py: 20 poses, 0.7-1.6 m, 40 deg, seed 1)
    subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"), "--rig", str(rig_file),
                    "--target", "chessboard:9x6:60", "--poses", "20", "--near", "0.7", "--far", "1.6",
                    "--max-tilt", "40", "--seed", "1", "--samples", str(samples), "--out", str(out), "--overwrite"],
                   check=True, capture_output=True)
    return out


def housing_errors(rig: StereoRig, truth: StereoRig) -> dict:
    """Per camera: the free parameters' errors, mm (a flat port's distance; a dome's decentring)."""
    out = {}
    for side in ("left", "right"):
        got, true = getattr(rig, side).port, getattr(truth, side).port
        out[side] = [float(v) * 1e3 for v in (got.free_values() - true.free_values())[-3 if got.kind == "dome" else -1:]]
        if got.kind == "flat":
            out[side + "_tilt_deg"] = got.tilt_deg - true.tilt_deg
    return out


def evaluate(label: str, air_folder: Path, project_name: str, air_housings: bool) -> dict:
    project = load_project(SAMPLES / project_name)
    truth = StereoRig.from_dict(json.loads(project.truth.read_text())["rig"])
    outcome = calibrate_sets(read_stereo_set(air_folder), read_stereo_set(project.water), parse_target(project.target),
                             project.facts, air_housings=air_housings)
    _, ends = bar_ends(project.scenes["bar"])
    row = {"case": label, "air_housings": air_housings, "rms_px": outcome.refractive.rms_px,
           "housing_error_mm": housing_errors(outcome.refractive.rig, truth)}
    for kind, (lefts, rights) in ends.items():
        for name, rig in (("refractive", outcome.refractive.rig), ("pinhole (a)", outcome.baseline.rig)):
            e = length_errors_pct(rig, lefts, rights)
            row[f"{name} {kind}"] = {"mean_pct": float(np.mean(e)), "max_pct": float(np.max(np.abs(e))),
                                     "rms_pct": float(np.sqrt(np.mean(e ** 2)))}
    return row


def table(rows: list) -> str:
    lines = ["| case | in-air views modelled | housing error (mm; a flat port's d, a dome's centre x, y, z) | "
             "bar, exact ends: mean / max (%) | bar, refined clicks: mean / max (%) | pinhole (a), refined clicks: "
             "RMS (%) | refractive, refined clicks: RMS (%) |", "|---|---|---|---:|---:|---:|---:|"]
    for r in rows:
        err = r["housing_error_mm"]
        housing = "; ".join(f"{side} " + ", ".join(f"{v:+.2f}" for v in err[side]) for side in ("left", "right"))
        ex, cl = r["refractive exact"], r["refractive clicked"]
        lines.append(f"| {r['case']} | {'through the housings' if r['air_housings'] else 'without housings'} "
                     f"| {housing} | {ex['mean_pct']:+.3f} / {ex['max_pct']:.3f} | {cl['mean_pct']:+.3f} / "
                     f"{cl['max_pct']:.3f} | {r['pinhole (a) clicked']['rms_pct']:.3f} | {cl['rms_pct']:.3f} |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", default="/tmp/uw_air_housings", help="folder for the rendered in-air set")
    parser.add_argument("--samples", type=int, default=16)
    args = parser.parse_args()
    flat_air = render_flat_air_through_housings(Path(args.work), args.samples)
    flat_own_air = SAMPLES / "flat_port_pair" / "air"
    dome_air = SAMPLES / "dome_port_pair" / "air"
    rows = [evaluate("flat ports, in-air images without housings (control)", flat_own_air, "flat_port_pair", False),
            evaluate("flat ports, in-air images with the housings on", flat_air, "flat_port_pair", True),
            evaluate("flat ports, in-air images with the housings on, housings ignored", flat_air, "flat_port_pair",
                     False),
            evaluate("domes, in-air images with the domes on", dome_air, "dome_port_pair", True),
            evaluate("domes, in-air images with the domes on, domes ignored", dome_air, "dome_port_pair", False)]
    text = table(rows)
    publish("air_housings", text + "\n\nMeasured by `python benchmarks/air_housings.py`.\n", {"rows": rows})
    print(text)


if __name__ == "__main__":
    main()
