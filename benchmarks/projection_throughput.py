"""Forward-projection throughput of RefractiveCamera.project against the brute-force Fermat
reference, measured in the same run on one core, with the accuracy of both.

    python benchmarks/projection_throughput.py [--points 1000000] [--reference-points 300]

Writes benchmarks/results/projection_throughput.{md,json} and prints the table. The points are
random points in the field of view of the sample rig's cameras (flat ports), of the example dome
rig's left camera and of the example tank rig's right camera (its flat port derived from the shared
interface), at 0.3-15 m.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, before numpy is imported

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))  # accuracy_doc

from accuracy_doc import publish  # noqa: E402

from uw_stereo_addon import StereoRig  # noqa: E402
from uw_stereo_addon.geometry.examples import example_rig  # noqa: E402
from uw_stereo_addon.geometry.fermat import fermat_project  # noqa: E402


def random_points(cam, n, rng):
    """Points (n, 3) in water on the rays of random pixels, at random depths 0.3-15 m."""
    w, h = cam.image_size
    px = rng.uniform([0.0, 0.0], [w - 1.0, h - 1.0], (n, 2))
    rays = cam.backproject(px)
    depth = rng.uniform(0.3, 15.0, n)
    s = (depth - rays.origins @ cam.axis) / (rays.directions @ cam.axis)
    return px, rays.origins + s[:, None] * rays.directions


def best_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--reference-points", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    rig = StereoRig.load_json(REPO / "sample_projects" / "flat_port_pair" / "rig.json")
    rng = np.random.default_rng(0)
    rows = []
    dome, tank = example_rig("dome").left, example_rig("tank").right
    cameras = (("flat: left (d 25 mm, t 8 mm)", rig.left), ("flat: right (d 70 mm, t 25 mm, tilt 2 deg)", rig.right),
               ("dome: R 50 mm, t 7 mm, decentred (1.5, -1.0, -5.0) mm", dome),
               ("shared tank wall: right camera (d 120 mm, t 10 mm, tilt 7 deg)", tank))
    for name, cam in cameras:
        px, X = random_points(cam, args.points, rng)
        t_fast = best_time(lambda: cam.project(X), args.repeats)
        err_fast = float(np.abs(cam.project(X).pixels - px).max())
        Xr, pxr = X[: args.reference_points], px[: args.reference_points]
        t_ref = best_time(lambda: fermat_project(cam, Xr), 1)
        err_ref = float(np.abs(fermat_project(cam, Xr) - pxr).max())
        fast_rate, ref_rate = args.points / t_fast, args.reference_points / t_ref
        rows.append({"camera": name, "points": args.points, "project_points_per_s": fast_rate,
                     "fermat_points_per_s": ref_rate, "speed_ratio": fast_rate / ref_rate,
                     "project_max_error_px": err_fast, "fermat_max_error_px": err_ref})

    lines = ["| camera | `project` (points/s, 1 core) | Fermat reference (points/s) | ratio | max round-trip error `project` / reference (px) |",
             "|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['camera']} | {r['project_points_per_s']:.3g} | {r['fermat_points_per_s']:.3g} "
                     f"| {r['speed_ratio']:.0f}x | {r['project_max_error_px']:.1e} / {r['fermat_max_error_px']:.1e} |")
    table = "\n".join(lines)
    meta = {"python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
            "cpu_count": os.cpu_count()}
    md = (f"{table}\n\nMeasured by `python benchmarks/projection_throughput.py` "
          f"(numpy {meta['numpy']}, {meta['machine']}, one thread).\n")
    publish("projection_throughput", md, {"rows": rows, "meta": meta})
    print(table)


if __name__ == "__main__":
    main()
