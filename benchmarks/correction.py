"""Correction and rectification (issue 5): accuracy on Cycles renders, speed and memory at 20 MP.

Accuracy: for each housing (thin port at the lens, thick tilted port far from it) two chessboard
sets are rendered at 1600x1200 by scripts/render_stereo_set.py (skipped when the folder exists in
--work): 40 mm squares over 0.5-4 m (whole boards in both views only fit from about 1.9 m) and 20 mm
squares over 0.5-1.5 m, so the whole range is covered. The board corners are detected in the ORIGINAL images and mapped exactly into the
rectified images; their vertical disparity (|y_left - y_right|, px) is the figure. Rectifications:
corrected with the best-fit virtual centre (default), corrected with the camera centre ([1]'s
reference-distance method), and the in-air pinhole model used unchanged (uncorrected; [1] Fig.
10). Also with the corners' exact projections instead of the detections (the model's share alone).
The true rig of the renders is used, so the figure is the correction's, not the calibration's.

Speed: maps for a 5200x3900 (20 MP) camera, built (both cameras, with the residual maps), peak
memory of the build (tracemalloc), and remapping a 20 MP 8-bit colour image with the cached maps
against a bare cv2.remap of the same image and maps in the same run (median of 5).

    python benchmarks/correction.py --work /tmp/uw_bench [--render]

Writes benchmarks/results/correction.{md,json}.
"""

import json
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402
from calibration_accuracy import render_arguments  # noqa: E402

from uw_stereo_addon.calibration.observations import detect_set  # noqa: E402
from uw_stereo_addon.geometry.examples import example_rig  # noqa: E402
from uw_stereo_addon.geometry.refractive import RefractiveCamera  # noqa: E402
from uw_stereo_addon.geometry.rig import StereoRig  # noqa: E402
from uw_stereo_addon.imaging.imagesets import read_stereo_set  # noqa: E402
from uw_stereo_addon.imaging.targets import parse_target  # noqa: E402
from uw_stereo_addon.rectification.correction import rectify  # noqa: E402
from uw_stereo_addon.rectification.images import StereoMaps, residual_stats  # noqa: E402

RANGE_M = (0.5, 4.0)
SETS = {"range": ("chessboard:9x6:40", 14, 0.5, 4.0, 5), "near": ("chessboard:9x6:20", 10, 0.5, 1.5, 6)}
BINS_M = ((0.5, 1.0), (1.0, 2.0), (2.0, 4.1))


def render_missing(work: Path, housing: str, samples: int) -> list[Path]:
    folders = []
    for name, (target, poses, near, far, seed) in SETS.items():
        folder = work / f"{housing}_{name}"
        if not (folder / "ground_truth.json").is_file():
            rig_file = work / f"{housing}.json"
            example_rig(housing).save_json(rig_file, overwrite=True)
            subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"), "--rig", str(rig_file),
                            "--target", target, "--poses", str(poses), "--near", str(near), "--far", str(far),
                            "--max-tilt", "30", "--seed", str(seed), "--samples", str(samples), "--out", str(folder),
                            "--overwrite"], check=True, capture_output=True)
        folders.append(folder)
    return folders


def in_air(rig: StereoRig) -> StereoRig:
    return StereoRig(left=RefractiveCamera(pinhole=rig.left.pinhole), right=RefractiveCamera(pinhole=rig.right.pinhole),
                     R=rig.R, T=rig.T)


def corners(folder: Path):
    """Matched corners of every stereo view: (left px, right px, exact left, exact right, depth m)."""
    data = json.loads((folder / "ground_truth.json").read_text())
    gt = {im["name"]: im for im in data["images"]}
    det = detect_set(read_stereo_set(folder), parse_target(data["target"]["spec"]))
    rows = {k: [] for k in ("left", "right", "exact_left", "exact_right", "depth")}
    for v in det.stereo_views:
        im = gt[v.name]
        rows["left"].append(v.left)
        rows["right"].append(v.right)
        rows["exact_left"].append(np.array(im["pixels_left"])[v.ids])
        rows["exact_right"].append(np.array(im["pixels_right"])[v.ids])
        rows["depth"].append(np.array(im["points_left_m"])[v.ids, 2])
    return {k: np.concatenate(v) for k, v in rows.items()}


def vertical_disparity(rect, left, right) -> np.ndarray:
    return np.abs(rect.left.from_original(left)[:, 1] - rect.right.from_original(right)[:, 1])


def accuracy(work: Path, housing: str, samples: int) -> dict:
    folders = render_missing(work, housing, samples)
    rig = StereoRig.from_dict(json.loads((folders[0] / "ground_truth.json").read_text())["rig"])
    sets = [corners(f) for f in folders]
    c = {k: np.concatenate([s[k] for s in sets]) for k in sets[0]}
    methods = {"corrected, best-fit centre": rectify(rig, RANGE_M),
               "corrected, camera centre ([1])": rectify(rig, RANGE_M, centre="camera"),
               "in-air pinhole model (uncorrected)": rectify(in_air(rig), RANGE_M, require_housings=False)}
    out = {"housing": housing, "corners": int(len(c["depth"])), "methods": {}}
    out["depth_m"] = [float(c["depth"].min()), float(c["depth"].max())]
    for name, rect in methods.items():
        row = {}
        for how, (l, r) in (("detected", (c["left"], c["right"])), ("exact", (c["exact_left"], c["exact_right"]))):
            vd = vertical_disparity(rect, l, r)
            row[how] = {"median_px": float(np.median(vd)), "max_px": float(np.max(vd)),
                        "bins": {f"{a:g}-{b:g} m": [float(np.median(vd[(c["depth"] >= a) & (c["depth"] < b)]))
                                                    if np.any((c["depth"] >= a) & (c["depth"] < b)) else None,
                                                    float(np.max(vd[(c["depth"] >= a) & (c["depth"] < b)]))
                                                    if np.any((c["depth"] >= a) & (c["depth"] < b)) else None]
                                 for a, b in BINS_M}}
        row["residual_max_px"] = max(s["max_px"] for _, s in residual_stats(rect).values())
        out["methods"][name] = row
    return out


def speed(repeats: int = 5) -> dict:
    import cv2

    rig = example_rig("thick_far").scaled(3.25)  # 5200 x 3900 px
    w, h = rig.left.image_size
    tracemalloc.start()
    t0 = time.perf_counter()
    rect = rectify(rig, RANGE_M)
    maps = StereoMaps(rect)
    t_maps = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    t0 = time.perf_counter()
    residual_stats(rect)
    t_residuals = time.perf_counter() - t0
    image = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    fixed = maps.fixed_point("left")
    floats = rect.left.maps()
    timings = {"ours (cached fixed-point maps)": [], "bare cv2.remap, same fixed-point maps": [],
               "bare cv2.remap, float32 maps": []}
    for _ in range(repeats):
        for name, call in (("ours (cached fixed-point maps)", lambda: maps.remap("left", image)),
                           ("bare cv2.remap, same fixed-point maps",
                            lambda: cv2.remap(image, fixed[0], fixed[1], cv2.INTER_LINEAR)),
                           ("bare cv2.remap, float32 maps",
                            lambda: cv2.remap(image, floats[0], floats[1], cv2.INTER_LINEAR))):
            t0 = time.perf_counter()
            call()
            timings[name].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in timings.items()}
    map_bytes = sum(a.nbytes for a in fixed)
    return {"image": f"{w}x{h}", "megapixels": w * h / 1e6, "maps_both_cameras_s": t_maps,
            "residual_maps_s": t_residuals, "peak_memory_mb": peak / 1e6, "one_fixed_point_map_mb": map_bytes / 1e6,
            "remap_s": med, "remap_mp_per_s": {k: w * h / 1e6 / v for k, v in med.items()},
            "ours_vs_bare_same_maps": med["bare cv2.remap, same fixed-point maps"] / med["ours (cached fixed-point maps)"],
            "threads": cv2.getNumThreads()}


def table(results: list, sp: dict) -> str:
    lines = ["| housing | rectification | detected corners: median / max (px) | exact corners: median / max (px) "
             "| median / max by distance, detected (px) | residual map max (px) |", "|---|---|---|---|---|---:|"]
    for r in results:
        for name, row in r["methods"].items():
            bins = ", ".join(f"{k}: {v[0]:.3f} / {v[1]:.3f}" for k, v in row["detected"]["bins"].items()
                             if v[0] is not None)
            lines.append(f"| {r['housing']} | {name} | {row['detected']['median_px']:.3f} / "
                         f"{row['detected']['max_px']:.3f} | {row['exact']['median_px']:.3f} / {row['exact']['max_px']:.3f} "
                         f"| {bins} | {row['residual_max_px']:.2f} |")
    lines += ["", "| 20 MP speed and memory | value |", "|---|---|",
              f"| image | {sp['image']} ({sp['megapixels']:.1f} MP), {sp['threads']} OpenCV threads |",
              f"| maps, both cameras (rectify + nodes + interpolation + fixed point) | {sp['maps_both_cameras_s']:.2f} s |",
              f"| residual maps, both cameras | {sp['residual_maps_s']:.2f} s |",
              f"| peak memory of the map build | {sp['peak_memory_mb']:.0f} MB (one fixed-point map: "
              f"{sp['one_fixed_point_map_mb']:.0f} MB) |"]
    for k, v in sp["remap_mp_per_s"].items():
        lines.append(f"| remap 8-bit BGR, {k} | {v:.0f} MP/s ({sp['remap_s'][k] * 1e3:.0f} ms) |")
    lines.append(f"| ours / bare cv2.remap with the same maps (throughput ratio) | {sp['ours_vs_bare_same_maps']:.2f}x |")
    return "\n".join(lines)


def main():
    parser = render_arguments(__doc__.split("\n\n")[0])
    args = parser.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if not args.render:
        missing = [h for h in args.housings for name in SETS
                   if not (work / f"{h}_{name}" / "ground_truth.json").is_file()]
        if missing:
            parser.error(f"no rendered sets for {', '.join(missing)} in {work}; pass --render")
    results = [accuracy(work, h, args.samples) for h in args.housings]
    sp = speed()
    text = table(results, sp)
    md = (text + f"\n\nMeasured by `python benchmarks/correction.py` on 1600x1200 Cycles renders ({args.samples} "
          f"samples), boards at {RANGE_M[0]:g}-{RANGE_M[1]:g} m, the renders' true rig.\n")
    publish("correction", md, {"accuracy": results, "speed": sp})
    print(text)


if __name__ == "__main__":
    main()
