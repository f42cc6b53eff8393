"""``plan-calibration``: before the dive, how well will the planned board views calibrate the housings?

    python -m uw_stereo_addon plan-calibration (--rig RIG.json | --design DESIGN.json)
        [--board chessboard:9x6:40] --water N NEAR FAR TILT [--air N NEAR FAR TILT]
        [--pixel-sigma PX] [--estimate-water] [--free-extrinsics] [--length-mm 500] [--ranges 1 2 3]
        [--target-d-mm MM [--max-views 40]] [--seed 0] [--out PLAN.json [--overwrite]]

prints the predicted 1-sigma of every calibrated parameter (planning.calibration_plan) and the
calibration's share of the sigma of a bar at a few depths; with ``--target-d-mm`` also the underwater
board poses that bring the port distance's sigma down to it (added to the planned views; without
``--water`` from none). ``--out`` writes all of it, with the rig carrying the predicted covariance, as JSON.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import UWStereoError, ValueRangeError
from . import options

KIND = "uw-stereo calibration plan"
VIEWS_METAVAR = ("N", "NEAR", "FAR", "TILT")
BOARD_KINDS = ("chessboard", "charuco", "circles")


def _views(values, flag: str, seed: int):
    """The :class:`PlannedViews` of ``--air`` / ``--water`` N NEAR FAR TILT (None when not given)."""
    from ..planning.calibration_plan import PlannedViews

    if values is None:
        return None
    count, near, far, tilt = values
    if not float(count).is_integer():
        raise ValueRangeError(f"{flag} N: expected a whole number of views, got {count:g}")
    try:
        return PlannedViews(int(count), (near, far), tilt, seed)
    except ValueRangeError as e:
        raise ValueRangeError(f"{flag}: {e}") from None


def _board(spec: str):
    from ..imaging.targets import parse_target

    board = parse_target(spec)
    if spec.split(":")[0].lower() not in BOARD_KINDS:
        raise ValueRangeError(f"--board {spec}: expected a flat calibration board ({', '.join(BOARD_KINDS)})")
    return board


def _rig(args):
    from ..geometry.rig import StereoRig
    from ..planning.design import RigDesign

    if args.rig:
        return StereoRig.load_json(args.rig), args.rig
    return RigDesign.load_json(args.design).rig(), args.design


def plan_lines(plan) -> list[str]:
    """The prediction as a readable table."""
    from ..planning.calibration_plan import unit

    lines = [f"predicted {plan.method} calibration, pixel sigma {plan.pixel_sigma:g} px: underwater views "
             f"{plan.water.describe()}" + (f"; in-air views {plan.air.describe()}" if plan.air else
                                          " (in-air intrinsics taken as exact)"),
             f"  {'parameter':<28} {'planned value':>16} {'1-sigma':>12}  unit"]
    for name, sigma in plan.sigmas.items():
        lines.append(f"  {name:<28} {plan.values[name]:>16.6g} {sigma:>12.3g}  {unit(name)}")
    lines.append(f"  {plan.length_m * 1e3:g} mm bar, calibration's share (mean over orientations across the view):")
    for depth, sigma in plan.length_sigma_mm.items():
        text = "does not fit in both images" if math.isnan(sigma) else f"{sigma:.3f} mm"
        lines.append(f"    at {depth:g} m: {text}")
    return lines


def recommendation_lines(rec) -> list[str]:
    """The recommended board poses as a readable table."""
    start = "none planned" if math.isinf(rec.start_sigma_d_mm) else f"{rec.start_sigma_d_mm:.3f} mm planned"
    lines = [f"recommended underwater boards for sigma(d) <= {rec.target_d_mm:g} mm (worse port; {start}):",
             f"  {'#':>3} {'depth (m)':>10} {'tilt (deg)':>11} {'tilt axis (deg)':>16} {'sigma d (mm)':>13}"]
    for k, (d, t, a, s) in enumerate(zip(rec.depths_m, rec.tilts_deg, rec.tilt_directions_deg, rec.sigma_d_mm), 1):
        lines.append(f"  {k:>3} {d:>10.2f} {t:>11.0f} {a:>16.0f} {s:>13.3f}")
    if rec.unseen_depths_m:
        lines.append(f"  (no candidate at {', '.join(f'{d:g}' for d in rec.unseen_depths_m)} m: the board does not fit "
                     f"in both images there)")
    lines.append(f"  {rec.advice}")
    return lines


def cmd_plan_calibration(args) -> int:
    from ..io.files import OutputExistsError, atomic_write_text
    from ..planning.board_recommendation import recommend
    from ..planning.calibration_plan import predict_calibration

    if args.out and Path(args.out).exists() and not args.overwrite:
        raise OutputExistsError(f"{args.out}: already exists; choose another name or pass --overwrite")
    if args.water is None and args.target_d_mm is None:
        raise UWStereoError("give --water N NEAR FAR TILT (the planned underwater boards), --target-d-mm, or both")
    water, air = _views(args.water, "--water", args.seed), _views(args.air, "--air", args.seed + 1)
    board = _board(args.board)
    rig, source = _rig(args)
    common = {"pixel_sigma": args.pixel_sigma, "estimate_water": args.estimate_water,
              "free_extrinsics": args.free_extrinsics}
    plan = rec = None
    if water is not None:
        plan = predict_calibration(rig, board, water=water, air=air, length_m=args.length_mm * 1e-3,
                                   ranges_m=args.ranges, **common)
        print("\n".join(plan_lines(plan)))
    if args.target_d_mm is not None:
        rec = recommend(rig, board, target_d_mm=args.target_d_mm, air=air, water=water, max_views=args.max_views,
                        **common)
        print("\n".join(recommendation_lines(rec)))
    if args.out:
        data = {"kind": KIND, "schema_version": 1, "source": str(source), "board": board.spec,
                "prediction": plan.to_dict() if plan else None, "recommendation": rec.to_dict() if rec else None,
                "rig": plan.rig.to_dict() if plan else None}
        atomic_write_text(args.out, json.dumps(data, indent=1, allow_nan=False) + "\n", overwrite=args.overwrite)
        print(f"wrote {args.out}")
    return 0


def add_plan_calibration(sub) -> None:
    source = options.parser()
    which = source.add_mutually_exclusive_group(required=True)
    which.add_argument("--rig", help="a rig JSON file (a calibrated rig or any other)")
    which.add_argument("--design", help="a rig design JSON file (planning.design: a rig before it is built)")
    views = options.parser()
    views.add_argument("--board", default="chessboard:9x6:40", help="the board, e.g. chessboard:9x6:40 (inner corners, "
                       "square mm), charuco:11x8:40, circles:7x5:40")
    views.add_argument("--water", type=float, nargs=4, metavar=VIEWS_METAVAR,
                       help="planned underwater views: how many, depth range (m, along the left optical axis), "
                            "max tilt (deg)")
    views.add_argument("--air", type=float, nargs=4, metavar=VIEWS_METAVAR,
                       help="planned in-air views of the same cameras; given, the plan is the joint adjustment "
                            "(intrinsics free); without, the two-step one (in-air intrinsics taken as exact)")
    views.add_argument("--seed", type=int, default=0,
                       help="seed of the simulated underwater board poses (the in-air ones: seed + 1)")
    model = options.parser()
    model.add_argument("--estimate-water", action="store_true", help="estimate the water index too")
    model.add_argument("--free-extrinsics", action="store_true",
                       help="free the stereo extrinsics underwater (always free in the joint adjustment)")
    model.add_argument("--length-mm", type=float, default=500.0, help="the bar whose length sigma is predicted (mm)")
    model.add_argument("--ranges", type=float, nargs="+", default=[1.0, 2.0, 3.0],
                       help="depths of the bar (m, along the left optical axis)")
    model.add_argument("--target-d-mm", type=float,
                       help="recommend underwater boards until sigma(d) of both ports is at most this (mm)")
    model.add_argument("--max-views", type=int, default=40, help="at most this many recommended boards")
    options.command(sub, "plan-calibration", "predict a calibration's precision from planned board views",
                    cmd_plan_calibration, source, views,
                    options.pixel_sigma("1-sigma of the detected board points in each image coordinate (px)"), model,
                    options.out("plan JSON file to write", required=False),
                    options.overwrite("replace an existing --out file"))
