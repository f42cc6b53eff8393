"""Calibration accuracy against truth the product did not compute: the bundled sample's Cycles renders
(sample_projects/flat_port_pair: 20 in-air and 16 underwater board pairs, 800x600) were made from the
rig in its truth.json. The CLI calibrates them as a user would; the housings, intrinsics and the
500 mm bars measured from their detected (saddle-refined) ends are compared with that truth.

Tolerances come from what these renders can pin down (docs/accuracy.md has the 1600x1200 benchmark,
where d is within 0.7 mm): here each port distance is 2.1-2.4 mm off with a reported sigma of
1.4-1.5 mm, so d is held to 3 sigma (and 3.5 mm); tilt to 0.1 deg, focal lengths to 0.1 % (0.05 %
measured), principal points to 0.5 px (0.23 px measured), bars to 0.1 % mean abs error (0.079 %
measured). A calibration that models the ports' glass as air (n_glass 1.0) must fail the same
check; smaller mistakes (1 mm of glass thickness, +0.06 in the glass index) move d by 0.2-2 mm,
inside its sigma on these renders, and are NOT caught by this set (the benchmark's 40 close in-air
views are what pins d to 1 mm).
"""

import csv
import json
import subprocess
import sys

import pytest
from conftest import REPO

from uw_stereo_addon import StereoRig

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
TRUTH = json.loads((SAMPLE / "truth.json").read_text())
FACTS = {"--glass-thickness-mm": ("8", "25"), "--n-glass": ("1.492", "1.517")}  # project.json's housings


def cli(*args):
    out = subprocess.run([sys.executable, "-m", "uw_stereo_addon", *map(str, args)], cwd=REPO, capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    return out


def calibrate(out, facts):
    args = ["calibrate", "--air", SAMPLE / "air", "--water", SAMPLE / "water", "--target", "chessboard:9x6:60",
            "--temperature", 15, "--salinity", 35, "--wavelength", 550, "--out", out]
    for flag, values in facts.items():
        args += [flag, *values]
    printed = cli(*args).stdout
    assert (out / "report.html").is_file() and str(out / "report.html") in printed  # the one-file report
    return StereoRig.load_json(out / "rig.json"), json.loads((out / "report.json").read_text())


def bar_errors_pct(rig_file, tmp_path, sample=SAMPLE) -> list[float]:
    """Relative errors (%) of a sample project's bars measured with ``rig_file`` from their clicked
    ends, refined onto the ends' checker targets ('corner'), against the rendered truth."""
    rows = [r for r in csv.DictReader((sample / "clicks.csv").open()) if r["set"] == "bar"]
    clicks = tmp_path / "bar_clicks.csv"
    with clicks.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    out = tmp_path / f"bars_{rig_file.parent.name}.csv"
    cli("measure", "--rig", rig_file, "--clicks", clicks, "--sets", f"bar={sample / 'bar'}", "--out", out)
    truth = json.loads((sample / "truth.json").read_text())["measurements"]
    return [abs(float(r["value_mm"]) / truth[r["label"]]["value_mm"] - 1) * 100
            for r in csv.DictReader(out.open())]


def problems(rig: StereoRig, report: dict, bars_pct: list[float]) -> list[str]:
    """What is out of tolerance against the rendered truth (empty: the calibration passes)."""
    truth = StereoRig.from_dict(TRUTH["rig"])
    found = []
    for side in ("left", "right"):
        cam, true = getattr(rig, side), getattr(truth, side)
        sigma_d = report["underwater"]["parameters"][f"{side}.interface_distance_m"]["sigma"]
        dd = cam.port.interface_distance_m - true.port.interface_distance_m
        if abs(dd) > min(3 * sigma_d, 0.0035):
            found.append(f"{side} d off by {dd * 1e3:+.2f} mm (sigma {sigma_d * 1e3:.2f} mm)")
        if abs(cam.port.tilt_deg - true.port.tilt_deg) > 0.1:
            found.append(f"{side} tilt off by {cam.port.tilt_deg - true.port.tilt_deg:+.3f} deg")
        for name in ("fx", "fy"):
            rel = getattr(cam.pinhole, name) / getattr(true.pinhole, name) - 1
            if abs(rel) > 0.001:
                found.append(f"{side} {name} off by {rel * 100:+.3f} %")
        for name in ("cx", "cy"):
            off = getattr(cam.pinhole, name) - getattr(true.pinhole, name)
            if abs(off) > 0.5:
                found.append(f"{side} {name} off by {off:+.2f} px")
    mean_pct = sum(bars_pct) / len(bars_pct)
    if mean_pct > 0.1:
        found.append(f"bars: mean abs error {mean_pct:.3f} %")
    return found


@pytest.mark.slow
def test_calibration_matches_the_rendered_truth_and_a_wrong_glass_fails(tmp_path):
    rig, report = calibrate(tmp_path / "true_facts", FACTS)
    bars = bar_errors_pct(tmp_path / "true_facts" / "rig.json", tmp_path)
    assert len(bars) == 6
    assert not problems(rig, report, bars)

    # the mutation: the same images calibrated with the glass modelled as air
    wrong = dict(FACTS, **{"--n-glass": ("1.0", "1.0")})
    rig_wrong, report_wrong = calibrate(tmp_path / "glass_as_air", wrong)
    found = problems(rig_wrong, report_wrong, bar_errors_pct(tmp_path / "glass_as_air" / "rig.json", tmp_path))
    assert any("d off" in p for p in found), found
