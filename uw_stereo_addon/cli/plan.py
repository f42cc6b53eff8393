"""``plan``: the predicted precision of one rig, or of several side by side, over a working volume,
before the dive (planning.precision; docs/planning.md)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from . import options

DEFAULT_RANGE_M = (0.5, 4.0)


def _rigs(args) -> dict:
    """{unique name: StereoRig} of every --rig and --design, in the order given."""
    from ..geometry.rig import StereoRig
    from ..planning.design import RigDesign

    sources = [("rig", p) for p in args.rig or []] + [("design", p) for p in args.design or []]
    if not sources:
        raise UWStereoError("plan: give at least one --rig RIG.json (a calibration) or --design DESIGN.json "
                            "(a planned rig)")
    rigs = {}
    for kind, path in sources:
        rig = StereoRig.load_json(path) if kind == "rig" else RigDesign.load_json(path).rig()
        name, k = Path(path).stem, 2
        while name in rigs:
            name, k = f"{Path(path).stem}_{k}", k + 1
        rigs[name] = rig
    return rigs


def _auto_xy(rigs, z_far: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y ranges (m) holding what any of the cameras sees at ``z_far``."""
    corners = []
    for rig in rigs:
        for cam, to_left in ((rig.left, lambda p: p), (rig.right, rig.left_from_right)):
            w, h = cam.image_size
            rays = cam.backproject(np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]]))
            o, d = to_left(rays.origins), rays.directions if cam is rig.left else rays.directions @ rig.R
            corners.append(o + (z_far - o[:, 2:]) / d[:, 2:] * d)
    c = np.concatenate(corners)
    return (float(c[:, 0].min()), float(c[:, 0].max())), (float(c[:, 1].min()), float(c[:, 1].max()))


def cmd_plan(args) -> int:
    from ..io.files import atomic_write_text, check_output_folder, folder_transaction
    from ..planning.pinhole import pinhole_absorbed_rig
    from ..planning.precision import Grid, check_settings, predict_volume
    from ..planning.report import comparison_markdown, comparison_rows, write_prediction

    rigs = _rigs(args)
    z = tuple(args.z or DEFAULT_RANGE_M)
    auto_x, auto_y = _auto_xy(rigs.values(), max(z))
    grid = Grid(x_m=tuple(args.x or auto_x), y_m=tuple(args.y or auto_y), z_m=z, shape=tuple(args.points))
    check_settings(args.pixel_sigma, args.length_mm * 1e-3, args.orientations)
    check_output_folder(args.out, args.overwrite, "plan")
    preds, written = {}, []
    with folder_transaction(args.out, overwrite=args.overwrite, job="plan") as out:  # every file, or none
        for name, rig in rigs.items():
            pinhole = None if args.no_pinhole else pinhole_absorbed_rig(rig, depth_range_m=tuple(args.pinhole_range))
            pred = predict_volume(rig, grid, pixel_sigma=args.pixel_sigma, length_m=args.length_mm * 1e-3,
                                  orientations=args.orientations, calibration=not args.no_calibration_share,
                                  pinhole_rig=pinhole)
            written += write_prediction(pred, out if len(rigs) == 1 else out / name, rig_name=name,
                                        ranges_m=args.ranges, plots=not args.no_plots)
            preds[name] = pred
        rows = comparison_rows(preds, args.ranges)
        table = comparison_markdown(rows)
        if len(rigs) > 1:
            written += [atomic_write_text(out / "comparison.md", table),
                        atomic_write_text(out / "comparison.json", json.dumps(rows, indent=1))]
            if not args.no_plots:
                from ..planning.plots import plot_range

                written.append(plot_range(preds, out / "comparison.png"))
        written = [Path(args.out) / Path(p).relative_to(out) for p in written]  # where they will be
    for path in written:
        print(f"wrote {path}")
    g = grid
    print(f"grid x {g.x_m[0]:.2f}..{g.x_m[1]:.2f}, y {g.y_m[0]:.2f}..{g.y_m[1]:.2f}, z {g.z_m[0]:.2f}..{g.z_m[1]:.2f} m, "
          f"{'x'.join(map(str, g.shape))} points; {args.pixel_sigma:g} px per image point, "
          f"{args.length_mm:g} mm length over {args.orientations} orientations")
    print(table, end="")
    return 0


def add_plan(sub) -> None:
    p = options.parser()
    p.add_argument("--rig", action="append", help="a calibrated rig (rig JSON; its calibration covariance is used "
                                                  "where it has one); repeat to compare")
    p.add_argument("--design", action="append", help="a planned rig (design JSON, docs/planning.md); repeat to compare")
    p.add_argument("--x", type=float, nargs=2, metavar=("LO", "HI"), help="grid x range, m (default: what the "
                                                                           "cameras see at the far range)")
    p.add_argument("--y", type=float, nargs=2, metavar=("LO", "HI"), help="grid y range, m (y down; default as x)")
    p.add_argument("--z", type=float, nargs=2, metavar=("NEAR", "FAR"),
                   help=f"grid range along the view, m (default {DEFAULT_RANGE_M[0]:g} {DEFAULT_RANGE_M[1]:g})")
    p.add_argument("--points", type=int, nargs=3, default=[50, 50, 50], metavar=("NX", "NY", "NZ"),
                   help="grid points along x, y, z")
    p.add_argument("--pixel-sigma", type=float, default=0.3, help="1-sigma of an image point, px (clicks ~0.3, "
                                                                  "refined target corners ~0.03)")
    p.add_argument("--length-mm", type=float, default=500.0, help="the length predicted (a 500 mm bar, a 300 mm fish)")
    p.add_argument("--orientations", type=int, default=13, help="orientations of the length per grid point")
    p.add_argument("--ranges", type=float, nargs="+", default=[1.0, 2.0, 3.0], help="ranges (m) of the summary table")
    p.add_argument("--pinhole-range", type=float, nargs=2, default=[1.0, 2.0], metavar=("NEAR", "FAR"),
                   help="board distances (m) of the simulated pinhole-absorbed calibration")
    p.add_argument("--no-pinhole", action="store_true", help="skip the pinhole-absorbed calibration's error")
    p.add_argument("--no-calibration-share", action="store_true", help="pixel noise only, even for a rig with a "
                                                                      "calibration covariance")
    p.add_argument("--no-plots", action="store_true", help="write JSON and CSV only")
    options.command(sub, "plan", "predicted precision of rigs over a working volume (plots, JSON, CSV)", cmd_plan, p,
                    *options.outputs("output folder", "replace earlier plan outputs in it"))
