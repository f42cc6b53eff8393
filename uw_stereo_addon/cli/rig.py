"""Rig file commands: ``refraction-table`` (the ports' image displacement over distance),
``export-yaml`` (the pinhole parts as OpenCV YAML) and ``water-index``."""

from __future__ import annotations

from . import options

DEFAULT_DISTANCES_M = (0.5, 0.8, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0)


def cmd_refraction_table(args) -> int:
    import math

    from ..errors import ValueRangeError
    from ..geometry.refraction_table import rig_table_lines, round_trip_px
    from ..geometry.rig import StereoRig, describe_camera

    for name, values in (("--distances", args.distances), ("--reference", [args.reference])):
        bad = [v for v in values if not (math.isfinite(v) and v > 0)]
        if bad:
            raise ValueRangeError(f"{name}: a distance must be a finite number of metres > 0, got {bad[0]}")
    rig = StereoRig.load_json(args.rig)
    print(f"rig {args.rig}: baseline {rig.baseline_m * 1e3:.1f} mm")
    for name, cam in (("left", rig.left), ("right", rig.right)):
        print("  " + describe_camera(name, cam))
        print(f"    exact model round trip project(backproject(px)) over the image at 0.2-20 m: "
              f"max {round_trip_px(cam):.2e} px")
    for line in rig_table_lines(rig, args.distances, reference_m=args.reference):
        print(line)
    return 0


def cmd_export_yaml(args) -> int:
    from ..geometry.rig import StereoRig

    options.refuse_out_over_inputs(args.output, args.rig)
    out = StereoRig.load_json(args.rig).export_opencv_yaml(args.output, overwrite=args.overwrite)
    print(f"wrote {out}")
    return 0


def cmd_water_index(args) -> int:
    from ..geometry.ports import water_index

    print(f"{water_index(args.temperature, args.salinity, args.wavelength):.5f}")
    return 0


def add_refraction_table(sub) -> None:
    table = options.parser()
    table.add_argument("--distances", type=float, nargs="+", default=list(DEFAULT_DISTANCES_M), help="metres")
    table.add_argument("--reference", type=float, default=1.5, help="distance (m) of the absorbing-pinhole fit")
    options.command(sub, "refraction-table", "image displacement by the ports over distance", cmd_refraction_table,
                    options.rig_file(), table)


def add_export_yaml(sub) -> None:
    output = options.parser()
    output.add_argument("output", help="output .yaml file")
    options.command(sub, "export-yaml", "write the pinhole parts as an OpenCV FileStorage YAML", cmd_export_yaml,
                    options.rig_file(), output, options.overwrite("replace an existing output file"))


def add_water_index(sub) -> None:
    options.command(sub, "water-index", "refractive index of water (Quan & Fry 1995)", cmd_water_index,
                    options.water(20.0, 0.0, ("degC (0-30)", "psu (0-35)", "nm (400-700)")))
