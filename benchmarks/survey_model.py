"""A rendered survey of 300 pairs end to end from one command, with the set's model, against the
renders' truth.

The thick far port's example rig at 800x600 (Cycles, 4 samples) looking at the textured surface
(surface:500) from 300 poses at 1.2-2.5 m, tilts up to 40 deg (rendered once into --work by
scripts/render_stereo_set.py: about 35 min on 2 cores; kept there). One `survey` command with
`"model": true` on a local cluster of 2 workers: every pair's fast-path surface, then the set's
model (COLMAP with sequential matching, the exact adjustment on refined pixels), the merged and
the fused surfaces. Reported: the command's time, the pairs registered, each pair's pose against
the truth (the reference pair held at it, and after the best rigid fit of all camera centres) and
its translation's error over its 1-sigma, the model's points, the merged surfaces and the fused
mesh against the true surface.

    python benchmarks/survey_model.py [--work /tmp/uw_survey300]

Writes benchmarks/results/survey_model.md (and .json).
"""

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402
from model_adjustment import aligned_errors  # noqa: E402
from reconstruction import surface_error  # noqa: E402

from uw_stereo_addon.geometry.examples import example_rig  # noqa: E402
from uw_stereo_addon.geometry.world import world_from_rig  # noqa: E402
from uw_stereo_addon.imaging.specimens import Surface  # noqa: E402
from uw_stereo_addon.io.ply import read_surface  # noqa: E402

PAIRS = 300
RENDER = ("--target", "surface:500", "--poses", str(PAIRS), "--near", "1.2", "--far", "2.5", "--max-tilt", "40",
          "--seed", "21", "--scale", "0.5", "--samples", "4")


def rendered(work: Path) -> Path:
    """The 300 rendered pairs (left/, right/, ground_truth.json), rendered once into ``work``."""
    folder = work / "transect"
    if not (folder / "ground_truth.json").is_file():
        rig_file = example_rig("thick_far").save_json(work / "thick_far_rig.json", overwrite=True)
        subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"), "--rig", str(rig_file), *RENDER,
                        "--out", str(folder), "--overwrite"], check=True, cwd=REPO)
    return folder


def survey_folder(work: Path, renders: Path) -> Path:
    folder = work / "survey"
    folder.mkdir(exist_ok=True)
    if not (folder / "transect").exists():
        (folder / "transect").symlink_to(renders)
    (folder / "rig.json").write_text((renders / "rig_rendered.json").read_text())
    (folder / "survey.json").write_text(json.dumps({"kind": "uw_stereo.survey", "name": "rendered transect",
                                                    "rig": "rig.json", "sets": ["transect"], "range_m": [1.0, 3.0],
                                                    "step_px": 4, "model": True}))
    return folder


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="/tmp/uw_survey300")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    renders = rendered(work)
    folder, out = survey_folder(work, renders), work / f"out_{time.strftime('%Y%m%d_%H%M%S')}"
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "uw_stereo_addon", "survey", str(folder), "--out", str(out),
                          "--workers", "2"], cwd=REPO, capture_output=True, text=True, check=True)
    seconds = time.perf_counter() - t0
    pair_lines = [line for line in run.stdout.splitlines() if line.startswith("pair ")]
    rate = float(re.search(r"([\d.]+) pairs/s", pair_lines[-1]).group(1))
    model = json.loads((out / "model" / "transect" / "model.json").read_text())
    poses = json.loads((out / "model" / "transect" / "poses.json").read_text())
    gt = json.loads((renders / "ground_truth.json").read_text())
    truth = {i["name"]: (np.array(i["left_from_target"]["R"]), np.array(i["left_from_target"]["t_m"]))
             for i in gt["images"]}
    R0, t0_ = truth[poses["reference_pair"] + ".png"]
    position, angle, centres, true_centres, z = [], [], [], [], []
    for stem, M in poses["left_from_reference"].items():
        M = np.array(M)
        Ro, to = truth[stem + ".png"]
        R_true, t_true = Ro @ R0.T, to - Ro @ R0.T @ t0_
        centres.append(-M[:3, :3].T @ M[:3, 3])
        true_centres.append(-R_true.T @ t_true)
        position.append(float(np.linalg.norm(centres[-1] - true_centres[-1]) * 1e3))
        angle.append(float(np.degrees(np.arccos(np.clip((np.trace(M[:3, :3] @ R_true.T) - 1) / 2, -1, 1)))))
        sigma_mm = model["pose_sigma_mm"][stem + ".png"]
        if stem != poses["reference_pair"] and sigma_mm > 0:  # the translation's error over its 1-sigma
            z.append(float(np.linalg.norm(M[:3, 3] - t_true) * 1e3 / sigma_mm))
    aligned = aligned_errors(np.array(centres), np.array(true_centres)) * 1e3
    surface = Surface(size_m=0.5)
    e_model = surface_error(surface, (read_surface(out / "model" / "transect" / "points.ply").points - t0_) @ R0) * 1e3
    merged = read_surface(out / "model" / "transect" / "merged_points.ply").points @ world_from_rig()[:3, :3]
    e_merged = surface_error(surface, (merged - t0_) @ R0) * 1e3
    fused = read_surface(out / "model" / "transect" / "fused_mesh.ply").points @ world_from_rig()[:3, :3]
    e_fused = surface_error(surface, (fused - t0_) @ R0) * 1e3
    result = {"pairs": PAIRS, "seconds": seconds, "pairs_per_s": rate, "registered": len(model["registered"]),
              "matching": model["matching"], "rms_px": model["adjusted_rms_px"], "model_points": model["model_points"],
              "position_mm": position, "angle_deg": angle, "aligned_mm": aligned.tolist(),
              "model_surface_median_mm": float(np.median(np.abs(e_model))),
              "merged_surface_median_mm": float(np.median(np.abs(e_merged))),
              "merged_surface_p95_mm": float(np.percentile(np.abs(e_merged), 95)),
              "fused_surface_median_mm": float(np.median(np.abs(e_fused))),
              "fused_surface_p95_mm": float(np.percentile(np.abs(e_fused), 95)),
              "error_over_sigma_rms": float(np.sqrt(np.mean(np.square(z))))}
    within = f"{int(np.sum(np.array(position) < 1.0))} / {int(np.sum(np.array(angle) < 0.05))}"
    lines = ["| pairs | one command (min) | pairs/s (2 workers) | registered | matching | RMS (px) | "
             "camera centre off the truth, median / 95 % / max (mm) | after a rigid fit, max (mm) | angle, max (deg) | "
             "pairs within 1 mm / 0.05 deg | translation error over its 1-sigma (RMS) | model points on the surface, "
             "median (mm) | merged surfaces, median / 95 % (mm) | fused mesh, median / 95 % (mm) |",
             "|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
             f"| {PAIRS} | {seconds / 60:.1f} | {rate:.2f} | {result['registered']} | {result['matching']} | "
             f"{result['rms_px']:.3f} | {np.median(position):.2f} / {np.percentile(position, 95):.2f} / {max(position):.2f} "
             f"| {aligned.max():.2f} | {max(angle):.3f} | {within} | {result['error_over_sigma_rms']:.1f} | "
             f"{result['model_surface_median_mm']:.3f} | "
             f"{result['merged_surface_median_mm']:.2f} / {result['merged_surface_p95_mm']:.2f} | "
             f"{result['fused_surface_median_mm']:.2f} / {result['fused_surface_p95_mm']:.2f} |"]
    text = "\n".join(lines)
    md = text + f"\n\nMeasured by `python benchmarks/survey_model.py --work {args.work}` (renders cached there).\n"
    publish("survey_model", md, result)
    print(text)


if __name__ == "__main__":
    main()
