"""The per-pixel oracle at full resolution: Cycles against the exact model at every pixel.

For each example housing (uw_stereo_addon.geometry.examples: in air, the flat ports, the decentred
dome, the tank wall shared by both cameras): build the virtual rig in Blender, render a plane that
emits its own coordinates (operators/pixel_oracle.py) at three poses (1.0-2.6 m, tilted), both
cameras, and compare every pixel with RefractiveCamera.project of the point it saw. Then the same
for each housing built wrong (pixel_oracle.MUTANTS, the left camera, the middle pose) against the
true model: what the oracle sees of a construction error.

    python benchmarks/pixel_oracle.py [--scale 1.0]

Writes benchmarks/results/pixel_oracle.{md,json} and its section of docs/accuracy.md.
"""

import argparse
import os
import platform
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))  # accuracy_doc
sys.path.insert(0, str(REPO / "scripts"))

from accuracy_doc import publish  # noqa: E402
from dev_blender import enable_extension  # noqa: E402

#: (depth m, tilt about x deg, tilt about y deg, offset x m): near and steep, middle, far
POSES = ((1.0, -30.0, 25.0, 0.0), (1.6, 20.0, -15.0, 0.1), (2.6, 10.0, 35.0, -0.2))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scale", type=float, default=1.0, help="image scale (1.0 = 1600x1200)")
    args = parser.parse_args()

    enable_extension()
    import bpy
    import dev_blender
    import numpy as np

    examples = dev_blender.core("geometry.examples")
    oracle = dev_blender.operators("pixel_oracle")
    housings = (sorted(examples.HOUSINGS) + sorted(examples.DOME_HOUSINGS) + sorted(examples.INTERFACES))
    rows, mutants = [], []
    for housing in housings:
        rig = examples.example_rig(housing).scaled(args.scale)
        figures = [f for pose in POSES
                   for f in oracle.check_rig(bpy.context.scene, rig, rig, oracle.plane_pose(*pose)).values()]
        pixels = sum(f["pixels"] for f in figures)
        rows.append({"housing": housing, "pixels": pixels,
                     "rms_px": float(np.sqrt(sum(f["rms"] ** 2 * f["pixels"] for f in figures) / pixels)),
                     "p999_px": max(f["p999"] for f in figures), "cracks": sum(f["cracks"] for f in figures),
                     "seconds_per_image": float(np.mean([f["seconds"] for f in figures]))})
        print(rows[-1], flush=True)
    for housing, attribute, delta in oracle.MUTANTS:
        truth = examples.example_rig(housing).scaled(args.scale)
        f = oracle.check_rig(bpy.context.scene, oracle.built_wrong(truth, attribute, delta), truth,
                             oracle.plane_pose(*POSES[1]), sides=("Left",))["Left"]
        mutants.append({"housing": housing, "parameter": attribute, "delta": np.ravel(delta).tolist(),
                        "rms_px": f["rms"], "p999_px": f["p999"]})
        print(mutants[-1], flush=True)

    w, h = examples.example_rig("air").scaled(args.scale).left.image_size
    air = rows[[r["housing"] for r in rows].index("air")]["seconds_per_image"]
    lines = ["| housing | pixels compared | RMS (px) | 99.9th percentile (px) | cracks | render s per image "
             "| vs in air |", "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['housing']} | {r['pixels']} | {r['rms_px']:.5f} | {r['p999_px']:.5f} | {r['cracks']} "
                     f"| {r['seconds_per_image']:.1f} | {r['seconds_per_image'] / air:.2f}x |")
    lines += ["", "| housing built wrong | parameter off by | RMS against the true model (px) | "
              "99.9th percentile (px) |", "|---|---|---:|---:|"]
    for m in mutants:
        delta = ", ".join(f"{d:+g}" for d in m["delta"])
        lines.append(f"| {m['housing']} | {m['parameter']} {delta} | {m['rms_px']:.4f} | {m['p999_px']:.4f} |")
    table = "\n".join(lines)
    meta = {"resolution": [w, h], "poses": POSES, "cpu_count": os.cpu_count(), "machine": platform.machine(),
            "blender": bpy.app.version_string}
    md = (f"{table}\n\n{w}x{h}, Cycles 1 sample per pixel (Gaussian filter 0.01 px) on the CPU "
          f"({os.cpu_count()} cores), {len(POSES)} plane poses, both cameras; cracks are single pixels "
          f"more than {oracle.CRACK_PX} px from their neighbours' median (rays through a triangle edge of a "
          f"dome's cap that Cycles misses), left out of the RMS; measured by "
          f"`python benchmarks/pixel_oracle.py`.\n")
    publish("pixel_oracle", md, {"rows": rows, "mutants": mutants, "meta": meta})
    print(table)


if __name__ == "__main__":
    main()
