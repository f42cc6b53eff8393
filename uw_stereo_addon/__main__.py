"""Command line of the uw-stereo core: ``python -m uw_stereo_addon <command> ...``.

Commands:

- ``run PROJECT``: the main job on a project folder (for now: load its rig, check the camera models
  and print how far refraction moves image points, over distance);
- ``refraction-table RIG.json``: that table for any rig file;
- ``export-yaml RIG.json OUT.yaml``: the pinhole parts as an OpenCV FileStorage YAML;
- ``water-index``: refractive index of water from temperature, salinity and wavelength.

Errors in the input are reported in one line on stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .errors import UWStereoError
from .housing import water_index
from .refraction_table import format_table, points_at_depth, refraction_table
from .rig import StereoRig, describe_camera

DEFAULT_DISTANCES_M = (0.5, 0.8, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0)


def _round_trip_px(cam, depths_m=(0.2, 1.0, 5.0, 20.0)) -> float:
    """Worst |project(backproject(px)) - px| over the image (every 10 px) and the given depths."""
    px = cam.pinhole.pixel_grid(10.0).reshape(-1, 2)
    worst = 0.0
    for depth in depths_m:
        if cam.port is not None and depth <= cam.port.outer_distance_m:
            continue
        back = cam.project(points_at_depth(cam, px, depth)).pixels
        worst = max(worst, float(np.nanmax(np.abs(back - px))))
    return worst


def _print_tables(rig: StereoRig, distances, reference_m: float) -> None:
    for name, cam in (("left", rig.left), ("right", rig.right)):
        if cam.port is None:
            print(f"\n{name} camera: no housing, no refraction.")
            continue
        print(f"\n{name} camera: image displacement by the port, over the whole image (grid every 40 px)")
        print(format_table(refraction_table(cam, distances, reference_m=reference_m), reference_m=reference_m))


def cmd_run(args) -> int:
    project = Path(args.project)
    rig_path = project / "rig.json"
    if not rig_path.is_file():
        raise UWStereoError(f"{project}: not a uw-stereo project (no rig.json in it)")
    rig = StereoRig.load_json(rig_path)
    print(f"project {project}: rig {rig_path.name}, baseline {rig.baseline_m * 1e3:.1f} mm")
    for name, cam in (("left", rig.left), ("right", rig.right)):
        print("  " + describe_camera(name, cam))
        print(f"    exact model round trip project(backproject(px)) over the image at 0.2-20 m: "
              f"max {_round_trip_px(cam):.2e} px")
    _print_tables(rig, DEFAULT_DISTANCES_M, args.reference)
    return 0


def cmd_refraction_table(args) -> int:
    rig = StereoRig.load_json(args.rig)
    _print_tables(rig, args.distances, args.reference)
    return 0


def cmd_export_yaml(args) -> int:
    rig = StereoRig.load_json(args.rig)
    out = rig.export_opencv_yaml(args.output, overwrite=args.overwrite)
    print(f"wrote {out}")
    return 0


def cmd_water_index(args) -> int:
    n = water_index(args.temperature, args.salinity, args.wavelength)
    print(f"{n:.5f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m uw_stereo_addon", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run the main job on a project folder (holding rig.json)")
    p.add_argument("project", help="project folder, e.g. sample_projects/flat_port_pair")
    p.add_argument("--reference", type=float, default=1.5, help="distance (m) of the absorbing-pinhole fit")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("refraction-table", help="image displacement by the ports over distance")
    p.add_argument("rig", help="rig JSON file")
    p.add_argument("--distances", type=float, nargs="+", default=list(DEFAULT_DISTANCES_M), help="metres")
    p.add_argument("--reference", type=float, default=1.5, help="distance (m) of the absorbing-pinhole fit")
    p.set_defaults(func=cmd_refraction_table)

    p = sub.add_parser("export-yaml", help="write the pinhole parts as an OpenCV FileStorage YAML")
    p.add_argument("rig", help="rig JSON file")
    p.add_argument("output", help="output .yaml file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.set_defaults(func=cmd_export_yaml)

    p = sub.add_parser("water-index", help="refractive index of water (Quan & Fry 1995)")
    p.add_argument("--temperature", type=float, default=20.0, help="degC (0-30)")
    p.add_argument("--salinity", type=float, default=0.0, help="psu (0-35)")
    p.add_argument("--wavelength", type=float, default=550.0, help="nm (400-700)")
    p.set_defaults(func=cmd_water_index)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except UWStereoError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
