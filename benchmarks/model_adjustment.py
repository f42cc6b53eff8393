"""Multi-pair models against the renders' truth: COLMAP's poses (registered on the rectified views)
and the exact adjustment (all poses and points against the original pixels through the housings),
for both example housings. Each housing's textured surface (surface:500) is rendered through Cycles
in 8 poses at 1.2-2.5 m, at 800x600 (about 3 min a housing on 2 cores) and at the rigs' own
1600x1200 (about 12 min; both cached in --work; the same poses), the model made with the TRUE rig of
the renders, and each pair's pose compared with the truth; the points against the known surface.
At 1600x1200 the product's default (the exact adjustment on refined pixels) only.

    python benchmarks/model_adjustment.py [--work /tmp/uw_model_bench]

Writes benchmarks/results/model_adjustment.md (and .json).
"""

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
from reconstruction import surface_error  # noqa: E402

from uw_stereo_addon.geometry.examples import example_rig  # noqa: E402
from uw_stereo_addon.geometry.rig import StereoRig  # noqa: E402
from uw_stereo_addon.imaging.imagesets import read_stereo_set  # noqa: E402
from uw_stereo_addon.imaging.specimens import Surface  # noqa: E402
from uw_stereo_addon.reconstruction.sfm import reconstruct_set  # noqa: E402

RENDER = ("--target", "surface:500", "--poses", "8", "--near", "1.2", "--far", "2.5", "--max-tilt", "40",
          "--seed", "4", "--samples", "16")
SCALES = {800: 0.5, 1600: 1.0}  # image width: the rigs' scale


def scene(work: Path, housing: str, width: int) -> Path:
    """The housing's rendered surface set at ``width`` (800 or 1600 px), rendered once into ``work``."""
    folder = work / f"{housing}_surface_{width}"
    if not (folder / "ground_truth.json").is_file():
        rig_file = example_rig(housing).save_json(work / f"{housing}_rig.json", overwrite=True)
        subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"), "--rig", str(rig_file), *RENDER,
                        "--scale", str(SCALES[width]), "--out", str(folder), "--overwrite"], check=True, cwd=REPO)
    return folder


def aligned_errors(model_centres: np.ndarray, true_centres: np.ndarray) -> np.ndarray:
    """Each camera centre's distance (m) from the truth after the rigid motion (no scale) that fits
    the model's centres best to the true ones (Kabsch): the errors free of the reference pair's own."""
    mc, mt = model_centres.mean(axis=0), true_centres.mean(axis=0)
    U, _, Vt = np.linalg.svd((true_centres - mt).T @ (model_centres - mc))
    R = U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return np.linalg.norm((model_centres - mc) @ R.T + mt - true_centres, axis=1)


def evaluate(folder: Path, adjust_poses: bool, refine_pixels: bool) -> dict:
    gt = json.loads((folder / "ground_truth.json").read_text())
    rig = StereoRig.from_dict(gt["rig"])
    truth = {Path(i["name"]).stem: (np.array(i["left_from_target"]["R"]), np.array(i["left_from_target"]["t_m"]))
             for i in gt["images"]}
    model = reconstruct_set(rig, read_stereo_set(folder), (1.0, 3.0), adjust_poses=adjust_poses,
                            refine_pixels=refine_pixels)
    R, t = truth[model.reference]
    position, centre, angle, sigma, centres, true_centres = [], [], [], [], [], []
    for stem, M in sorted(model.left_from_reference.items()):
        Ro, to = truth[stem]
        R_true, t_true = Ro @ R.T, to - Ro @ R.T @ t
        centres.append(-M[:3, :3].T @ M[:3, 3])
        true_centres.append(-R_true.T @ t_true)
        if stem == model.reference:
            continue
        position.append(float(np.linalg.norm(M[:3, 3] - t_true) * 1e3))
        centre.append(float(np.linalg.norm(centres[-1] - true_centres[-1]) * 1e3))
        angle.append(float(np.degrees(np.arccos(np.clip((np.trace(M[:3, :3] @ R_true.T) - 1) / 2, -1, 1)))))
        if model.pose_sigma:
            sigma.append(float(np.linalg.norm(model.pose_sigma[stem][3:]) * 1e3))
    aligned = aligned_errors(np.array(centres), np.array(true_centres)) * 1e3
    e = surface_error(Surface(size_m=0.5), (model.points - t) @ R) * 1e3
    return {"adjusted": adjust_poses, "refined": refine_pixels and adjust_poses,
            "registered": len(model.left_from_reference), "points": len(model.points),
            "position_mm": position, "centre_mm": centre, "aligned_centre_mm": aligned.tolist(), "angle_deg": angle,
            "sigma_mm": sigma, "surface_median_mm": float(np.median(np.abs(e))),
            "surface_p95_mm": float(np.percentile(np.abs(e), 95)), "rms_px": model.adjusted_rms_px}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="/tmp/uw_model_bench")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    variants = {800: ((False, False), (True, False), (True, True)), 1600: ((True, True),)}
    rows = {f"{h} {w}": [dict(evaluate(scene(work, h, w), *v), width=w) for v in variants[w]]
            for w in variants for h in ("thin_close", "thick_far")}
    names = {(False, False): "COLMAP (rectified views)", (True, False): "exact adjustment, COLMAP's keypoints",
             (True, True): "exact adjustment, refined pixels"}
    lines = ["| housing | images | poses | pairs | translation error, median / max (mm) | camera centre, max (mm) | "
             "camera centre after a rigid fit, max (mm) | angle, max (deg) | 1-sigma of a position, median (mm) | "
             "translation error over its 1-sigma, RMS / max | RMS (px) | surface error median / 95 % (mm) |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for key, results in rows.items():
        housing = key.split()[0]
        for r in results:
            sig = f"{np.median(r['sigma_mm']):.2f}" if r["sigma_mm"] else "-"
            z = np.array(r["position_mm"]) / np.array(r["sigma_mm"]) if r["sigma_mm"] else None
            honest = f"{np.sqrt(np.mean(z**2)):.1f} / {z.max():.1f}" if z is not None else "-"
            rms = f"{r['rms_px']:.3f}" if np.isfinite(r["rms_px"]) else "-"
            lines.append(f"| {housing} | {r['width']}x{r['width'] * 3 // 4} | {names[(r['adjusted'], r['refined'])]} | {r['registered']} | "
                         f"{np.median(r['position_mm']):.2f} / {max(r['position_mm']):.2f} | {max(r['centre_mm']):.2f} | "
                         f"{max(r['aligned_centre_mm']):.2f} | {max(r['angle_deg']):.3f} | {sig} | {honest} | {rms} | "
                         f"{r['surface_median_mm']:.2f} / {r['surface_p95_mm']:.2f} |")
    text = "\n".join(lines)
    md = text + f"\n\nMeasured by `python benchmarks/model_adjustment.py --work {args.work}` (renders cached there).\n"
    publish("model_adjustment", md, rows)
    print(text)


if __name__ == "__main__":
    main()
