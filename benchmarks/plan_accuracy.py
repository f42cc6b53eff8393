"""The precision planner against renders, and its speed (issue 17's acceptance).

1. Predicted vs measured on renders: for each housing (thin_close, thick_far: the example rigs at
   half size, 800x600), ``--poses`` 500 mm bars rendered by Cycles at 0.8-3.5 m (scripts/
   render_stereo_set.py; reused when present in --work). Each bar's ends are clicked 1 px off and
   refined onto their saddle points (as benchmarks/calibration_accuracy.py does) and triangulated
   with the TRUE rig, so the error is the end localisation's alone: what the planner's pixel share
   predicts. The click sigma is tuned on one housing's set (RMS offset of its refined ends from the
   exact projections, per coordinate) and used to predict the other's: the spread of the measured
   errors against the predicted sigmas (RMS of error / sigma: 1 = the prediction is right; the
   acceptance is within 25 %). The same prediction with refraction ignored (the cameras' in-air
   model at the same points) shows what the check catches.
2. Speed: ``plan`` on a 50x50x50 grid of a planned rig (the command, end to end, with and without
   the pinhole-absorbed error) and ``predict_volume`` for a planned rig and for a calibrated one
   (with a 30-parameter covariance), per grid point and against ``triangulate`` of 125 000 exact
   pixel pairs in the same run.

    python benchmarks/plan_accuracy.py --work /tmp/uw_plan [--render]

Writes benchmarks/results/plan_accuracy.{md,json} and its section of docs/accuracy.md.
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish
from calibration_accuracy import bar_ends

from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.planning.design import RigDesign
from uw_stereo_addon.planning.precision import Grid, length_sigma, observe, predict_volume
from uw_stereo_addon.reconstruction.triangulation import triangulate
from uw_stereo_addon.reconstruction.uncertainty import PARAMETERS

HOUSINGS = ("thin_close", "thick_far")
SCALE = 0.5  # 800x600
DESIGN = {"kind": "uw-stereo rig design", "schema_version": 1, "name": "benchmark design", "image_size_px": [1600, 1200],
          "pixel_pitch_um": 3.45, "focal_length_mm": 4.8, "baseline_mm": 250, "toe_in_deg": 3,
          "port": {"type": "flat", "interface_distance_mm": 40, "glass_thickness_mm": 15, "n_glass": 1.517},
          "water": {"n_water": 1.341}}


def render_missing(work: Path, housings, poses: int, samples: int) -> None:
    for h in housings:
        folder = work / f"{h}_bar800"
        if (folder / "ground_truth.json").is_file():
            continue
        rig_file = work / f"{h}.json"
        example_rig(h).save_json(rig_file, overwrite=True)
        subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"), "--rig", str(rig_file),
                        "--target", "scalebar:500", "--poses", str(poses), "--near", "0.8", "--far", "3.5",
                        "--max-tilt", "30", "--seed", "21", "--scale", str(SCALE), "--samples", str(samples),
                        "--out", str(folder), "--overwrite"], check=True, capture_output=True)


def bars(work: Path, housing: str) -> dict:
    """The housing's bars: the rig they were rendered with, true ends (m), refined ends (px) and the
    RMS of their offsets from the exact projections (px)."""
    folder = work / f"{housing}_bar800"
    gt = json.loads((folder / "ground_truth.json").read_text())
    depths, ends = bar_ends(folder)
    (lefts, rights), (exact_l, exact_r) = ends["clicked"], ends["exact"]
    offsets = np.concatenate([(lefts - exact_l).ravel(), (rights - exact_r).ravel()])
    true_ends = np.array([image["points_left_m"] for image in gt["images"]], dtype=float)
    return {"rig": StereoRig.from_dict(gt["rig"]), "depths": np.array(depths), "lefts": lefts, "rights": rights,
            "true_ends": true_ends,
            "click_sigma": float(np.sqrt(np.mean(offsets**2)))}


def predicted_vs_measured(rig, data: dict, click_sigma: float, predict_with=None) -> dict:
    """Measured errors (mm) of the bars with the true rig, predicted sigmas (mm) at their true ends
    (by ``predict_with``, default the true rig)."""
    n = len(data["depths"])
    tri = triangulate(rig, data["lefts"].reshape(-1, 2), data["rights"].reshape(-1, 2), pixel_sigma=click_sigma)
    X = tri.points.reshape(n, 2, 3)
    errors = (np.linalg.norm(X[:, 1] - X[:, 0], axis=1) - 0.5) * 1e3
    sigma, _ = length_sigma(predict_with or rig, data["true_ends"][:, 0], data["true_ends"][:, 1],
                            pixel_sigma=click_sigma)
    sigma = sigma * 1e3
    ok = np.isfinite(errors) & np.isfinite(sigma)
    z = errors[ok] / sigma[ok]
    return {"bars": int(ok.sum()), "errors_mm": errors.tolist(), "sigma_mm": sigma.tolist(),
            "depths_m": data["depths"].tolist(), "rms_error_mm": float(np.sqrt(np.mean(errors[ok] ** 2))),
            "rms_sigma_mm": float(np.sqrt(np.mean(sigma[ok] ** 2))), "spread": float(np.sqrt(np.mean(z**2)))}


def with_covariance(rig):
    """``rig`` with a 30-parameter calibration covariance (diagonal; sizes as the joint calibration
    of the renders reports them), for timing the calibration share."""
    sig = {"n_water": 2e-4, "interface_distance_m": 5e-4, "tilt_a": 3e-4, "tilt_b": 3e-4, "fx": 0.5, "fy": 0.5,
           "cx": 0.3, "cy": 0.3, "k1": 1e-4, "k2": 1e-4, "p1": 1e-5, "p2": 1e-5, "k3": 1e-4, "rx": 1e-4, "ry": 1e-4,
           "rz": 1e-4, "tx_m": 1e-4, "ty_m": 1e-4, "tz_m": 1e-4}
    names = [p for p in PARAMETERS if p != "n_water"]
    values = [sig[p.split(".")[1]] for p in names]
    meta = dict(rig.metadata, parameter_covariance={"names": names, "matrix": np.diag(np.square(values)).tolist()})
    return StereoRig(left=rig.left, right=rig.right, R=rig.R, T=rig.T, metadata=meta)


def speed() -> dict:
    design = RigDesign.from_dict(DESIGN)
    rig = design.rig()
    grid = Grid(x_m=(-2.0, 2.2), y_m=(-1.6, 1.6), z_m=(0.5, 4.0), shape=(50, 50, 50))
    n = int(np.prod(grid.shape))
    q, ok = observe(rig, grid.points())
    t0 = time.perf_counter()
    triangulate(rig, q[ok, :2], q[ok, 2:])
    t_ref = (time.perf_counter() - t0) * n / ok.sum()  # per 125 000 pairs
    timings = {}
    for name, r in (("planned rig", rig), ("calibrated rig (30-parameter covariance)", with_covariance(rig))):
        t0 = time.perf_counter()
        predict_volume(r, grid, pixel_sigma=0.3)
        timings[f"predict_volume, {name}"] = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "design.json"
        path.write_text(json.dumps(DESIGN))
        for label, extra in (("plan command (design, pinhole error, plots)", []),
                             ("plan command (design, --no-pinhole --no-plots)", ["--no-pinhole", "--no-plots"])):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "uw_stereo_addon", "plan", "--design", str(path), "--x", "-2", "2.2",
                            "--y", "-1.6", "1.6", "--z", "0.5", "4", "--out", str(Path(tmp) / label[:4]), "--overwrite",
                            *extra], check=True, capture_output=True, cwd=REPO)
            timings[label] = time.perf_counter() - t0
    return {"grid_points": n, "overlap_points": int(ok.sum()), "triangulate_125k_s": t_ref,
            "seconds": timings, "us_per_point": {k: v / n * 1e6 for k, v in timings.items()},
            "vs_triangulate": {k: v / t_ref for k, v in timings.items()}}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", required=True, help="folder for the rendered bar sets (reused when present)")
    parser.add_argument("--render", action="store_true", help="render the sets that are missing")
    parser.add_argument("--poses", type=int, default=30)
    parser.add_argument("--samples", type=int, default=16)
    args = parser.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if args.render:
        render_missing(work, HOUSINGS, args.poses, args.samples)
    data = {h: bars(work, h) for h in HOUSINGS}
    checks = []
    for tuned, reported in ((HOUSINGS[0], HOUSINGS[1]), (HOUSINGS[1], HOUSINGS[0])):
        rig = data[reported]["rig"]
        in_air = replace(rig, left=replace(rig.left, port=None), right=replace(rig.right, port=None))
        for model, predict_with in (("refractive (the planner)", rig), ("broken: refraction ignored", in_air)):
            r = predicted_vs_measured(rig, data[reported], data[tuned]["click_sigma"], predict_with)
            checks.append({"tuned_on": tuned, "reported_on": reported, "model": model,
                           "click_sigma_px": data[tuned]["click_sigma"],
                           "own_click_sigma_px": data[reported]["click_sigma"], **r})
    sp = speed()
    lines = [("| click sigma tuned on | predicted on | prediction | click sigma (px) | bars | RMS error (mm) "
              "| RMS predicted sigma (mm) | spread of error / sigma (1 = right) |"),
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for c in checks:
        lines.append(f"| {c['tuned_on']} | {c['reported_on']} | {c['model']} | {c['click_sigma_px']:.3f} | {c['bars']} | "
                     f"{c['rms_error_mm']:.3f} | {c['rms_sigma_mm']:.3f} | {c['spread']:.2f} |")
    lines += ["", (f"| 50x50x50 grid ({sp['overlap_points']} of {sp['grid_points']} points in the overlap) "
                   f"| seconds | us per grid point | vs triangulate of 125 000 pairs ({sp['triangulate_125k_s']:.2f} s) |"),
              "|---|---:|---:|---:|"]
    for k, v in sp["seconds"].items():
        lines.append(f"| {k} | {v:.2f} | {sp['us_per_point'][k]:.1f} | {sp['vs_triangulate'][k]:.1f}x |")
    table = "\n".join(lines)
    md = table + ("\n\nMeasured by `python benchmarks/plan_accuracy.py` (800x600 Cycles renders, 16 samples; "
                  "timings on this 2-core machine, ratios from the same run).\n")
    publish("plan_accuracy", md, {"checks": checks, "speed": sp})
    print(table)


if __name__ == "__main__":
    main()
