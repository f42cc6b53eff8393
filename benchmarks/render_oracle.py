"""The render-and-detect oracle at full resolution, and Cycles render time per stereo pair.

For each example housing (uw_stereo_addon.geometry.examples: the flat ports, the decentred dome, the
tank wall shared by both cameras): build the virtual rig in Blender, render a
9x6 chessboard (40 mm squares) at POSES poses (1-2.5 m) with Cycles at 1600x1200, detect the corners
with cv2.findChessboardCornersSB and compare with RefractiveCamera.project of the true corners.
Render time per pair is reported absolute and as a ratio against the camera in air (no port)
measured in the same run.

    python benchmarks/render_oracle.py [--poses 2] [--samples 16] [--scale 1.0]

Writes benchmarks/results/render_oracle.{md,json}.
"""

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))  # accuracy_doc
sys.path.insert(0, str(REPO / "scripts"))

from accuracy_doc import publish  # noqa: E402
from dev_blender import enable_extension  # noqa: E402


def detect_errors(folder: Path, target) -> list:
    """Distances (px) between detected and exactly projected target points, every image."""
    import cv2
    import numpy as np
    from dev_blender import core

    detect = core("imaging.detection").detect
    gt = json.loads((folder / "ground_truth.json").read_text())
    errors = []
    for image in gt["images"]:
        for side in ("left", "right"):
            found = detect(cv2.imread(str(folder / side / image["name"]), cv2.IMREAD_GRAYSCALE), target)
            if not found.found:
                raise RuntimeError(f"{side}/{image['name']}: board not detected")
            truth = np.array(image[f"pixels_{side}"])[found.ids]
            errors += list(np.linalg.norm(found.pixels - truth, axis=1))
    return errors


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--poses", type=int, default=2)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--scale", type=float, default=1.0, help="image scale (1.0 = 1600x1200)")
    args = parser.parse_args()

    enable_extension()
    import bpy
    import dev_blender
    import numpy as np

    examples = dev_blender.core("geometry.examples")  # the extension's own core, one copy per process
    HOUSINGS, example_rig = examples.HOUSINGS, examples.example_rig
    parse_target = dev_blender.core("imaging.targets").parse_target

    board = parse_target("chessboard:9x6:40")
    rows = []
    work = Path(tempfile.mkdtemp(prefix="uwstereo-oracle-"))
    housings = (["air"] + sorted(h for h in HOUSINGS if h != "air") + sorted(examples.DOME_HOUSINGS)
                + sorted(examples.INTERFACES))
    for housing in housings:
        bpy.ops.wm.read_homefile(use_empty=True)
        rig = example_rig(housing).scaled(args.scale)
        rig_file = rig.save_json(work / f"{housing}.json", overwrite=True)
        ops, s = bpy.ops.uw_stereo, bpy.context.scene.uw_stereo
        ops.load_rig(filepath=str(rig_file))
        ops.build_rig()
        s.target_spec = board.spec
        ops.add_target()
        s.pose_count, s.depth_near, s.depth_far, s.seed, s.max_tilt_deg = args.poses, 1.0, 2.5, 11, 30.0
        ops.generate_poses()
        s.samples, s.output_dir = args.samples, str(work / housing)
        t0 = time.perf_counter()
        ops.render_set()
        per_pair = (time.perf_counter() - t0) / args.poses
        e = np.array(detect_errors(work / housing, board))
        rows.append({"housing": housing, "rms_px": float(np.sqrt(np.mean(e**2))), "max_px": float(e.max()),
                     "corners": int(e.size), "seconds_per_pair": per_pair})
    air = rows[0]["seconds_per_pair"]
    w, h = rig.left.image_size
    lines = ["| housing | corners | RMS (px) | max (px) | render time per pair (s) | vs in air |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['housing']} | {r['corners']} | {r['rms_px']:.3f} | {r['max_px']:.3f} "
                     f"| {r['seconds_per_pair']:.1f} | {r['seconds_per_pair'] / air:.2f}x |")
    table = "\n".join(lines)
    meta = {"resolution": [w, h], "samples": args.samples, "poses": args.poses, "cpu_count": os.cpu_count(),
            "machine": platform.machine(), "blender": bpy.app.version_string}
    md = (f"{table}\n\n{w}x{h}, Cycles {args.samples} samples on the CPU ({os.cpu_count()} cores), "
          f"{args.poses} board poses at 1-2.5 m, both cameras; measured by "
          f"`python benchmarks/render_oracle.py`.\n")
    publish("render_oracle", md, {"rows": rows, "meta": meta})
    print(table)


if __name__ == "__main__":
    main()
