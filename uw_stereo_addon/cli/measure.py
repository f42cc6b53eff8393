"""``triangulate`` (pixel pairs -> 3-D points with sigma) and ``measure`` (end pairs, or a clicks
CSV, -> lengths with sigma): CSV in, CSV out; millimetres in the length columns."""

from __future__ import annotations

from pathlib import Path

from ..errors import UWStereoError
from ..measurement.dataset import QualityRules
from . import options

PAIR_COLUMNS = ("xl", "yl", "xr", "yr")
MAX_PIXEL_SIGMA_PX = 100.0  # a pixel noise beyond this is no measurement (a mistyped unit)


def check_pixel_sigma(sigma, option: str = "--pixel-sigma") -> None:
    """Before any work: a pixel noise is a finite number of pixels in (0, MAX_PIXEL_SIGMA_PX]."""
    import math

    from ..errors import ValueRangeError

    if not (math.isfinite(sigma) and 0 < sigma <= MAX_PIXEL_SIGMA_PX):
        raise ValueRangeError(f"pixel_sigma: expected positive pixels up to {MAX_PIXEL_SIGMA_PX:g} ({option}), "
                              f"got {sigma}")


def cmd_triangulate(args) -> int:
    import numpy as np

    from ..geometry.rig import StereoRig
    from ..io.tables import read_columns, write_table
    from ..reconstruction.triangulation import point_sigma, triangulate

    options.refuse_out_over_inputs(args.out, args.rig, args.pairs)
    check_pixel_sigma(args.pixel_sigma)
    rig = StereoRig.load_json(args.rig)
    c = read_columns(args.pairs, PAIR_COLUMNS)
    left_px, right_px = np.column_stack([c["xl"], c["yl"]]), np.column_stack([c["xr"], c["yr"]])
    tri = triangulate(rig, left_px, right_px, pixel_sigma=args.pixel_sigma)
    sig, with_calibration = point_sigma(rig, tri, left_px, right_px)
    out = dict(c)
    out.update({"X_m": tri.points[:, 0], "Y_m": tri.points[:, 1], "Z_m": tri.points[:, 2],
                "sigma_X_m": sig[:, 0], "sigma_Y_m": sig[:, 1], "sigma_Z_m": sig[:, 2],
                "gap_mm": tri.gap * 1e3, "reprojection_px": tri.reprojection_px, "valid": tri.valid.astype(int)})
    write_table(args.out, out, overwrite=args.overwrite)
    share = "pixel noise and calibration" if with_calibration else "pixel noise only (the rig has no covariance)"
    print(f"{int(tri.valid.sum())} of {len(tri.valid)} pairs triangulated (left camera frame, m; sigmas: {share}); "
          f"wrote {args.out}")
    if not tri.valid.all():
        print(f"warning: {int((~tri.valid).sum())} pair(s) do not triangulate in front of both cameras (valid 0)")
    return 0


def cmd_measure(args) -> int:
    given = [name for name in ("points", "clicks", "detections") if getattr(args, name) is not None]
    if len(given) != 1:
        raise UWStereoError("give one of --points (end pairs), --clicks (a clicks CSV, with --sets) or --detections "
                            "(a detector's COCO JSON or CSV, with --sets)")
    return _measure_points(args) if args.points else _measure_clicks(args)


def _measure_points(args) -> int:
    import numpy as np

    from ..geometry.rig import StereoRig
    from ..io.tables import read_columns, write_table
    from ..measurement.measures import MeasurementError, measure_segments

    options.refuse_out_over_inputs(args.out, args.rig, args.points)
    check_pixel_sigma(args.pixel_sigma)
    rig = StereoRig.load_json(args.rig)
    c = read_columns(args.points, tuple(f"{k}{i}" for i in (1, 2) for k in PAIR_COLUMNS))
    ends = {side: np.stack([np.column_stack([c[f"x{side}{i}"], c[f"y{side}{i}"]]) for i in (1, 2)], axis=1)
            for side in ("l", "r")}
    try:
        measured = measure_segments(rig, ends["l"], ends["r"], pixel_sigma=args.pixel_sigma)
    except MeasurementError as e:
        raise MeasurementError(f"{args.points}: {e}") from None
    out = dict(c)
    out.update({"length_mm": [m.length_m * 1e3 for m in measured], "sigma_mm": [m.sigma_m * 1e3 for m in measured],
                "sigma_pixels_mm": [m.sigma_pixels_m * 1e3 for m in measured],
                "sigma_calibration_mm": [np.nan if m.sigma_calibration_m is None else m.sigma_calibration_m * 1e3
                                         for m in measured],
                "range_m": [float(np.mean(m.range_m)) for m in measured],
                "gap_mm": [m.max_gap_m * 1e3 for m in measured],
                "reprojection_px": [m.max_reprojection_px for m in measured]})
    write_table(args.out, {k: np.asarray(v) for k, v in out.items()}, overwrite=args.overwrite)
    for i, m in enumerate(measured, start=1):
        print(f"{i}: {m.length_m * 1e3:.2f} +- {m.sigma_m * 1e3:.2f} mm at {float(np.mean(m.range_m)):.2f} m")
    print(f"wrote {args.out}")
    return 0


def _measure_clicks(args) -> int:
    """--clicks or --detections: measured on the images of --sets, written as the field dataset."""
    from ..geometry.rig import StereoRig
    from ..io.files import check_output_file
    from ..io.tables import write_table
    from ..measurement.dataset import QualityRules, write_fish_table
    from ..project.clicks import check_clicked, read_clicks
    from ..project.config import DEFAULT_PIXEL_SIGMA_PX
    from ..project.results import measure_clicks, records, results_columns, results_table

    rules = QualityRules(max_sigma_pct=args.max_sigma_pct, max_range_m=args.max_range_m, max_gap_mm=args.max_gap_mm,
                         max_obliquity_deg=args.max_obliquity_deg, max_reprojection_px=args.max_reprojection_px)
    for path in (args.out, args.fish_table):
        options.refuse_out_over_inputs(path, args.rig, args.clicks, args.detections,
                                       *(item.partition("=")[2] or None for item in args.sets or []))
        if path:
            check_output_file(path, args.overwrite)  # before the work, not after it
    rig = StereoRig.load_json(args.rig)
    scenes = {}
    for item in args.sets or []:
        name, sep, folder = item.partition("=")
        if not sep or not name or not folder:
            raise UWStereoError(f"--sets: expected NAME=FOLDER, got '{item}'")
        scenes[name] = Path(folder)
    if not scenes:
        raise UWStereoError("--sets: name the stereo sets the clicks or detections are in (NAME=FOLDER ...)")
    if args.detections:
        from ..measurement.detections import read_detections
        from ..project.seeds import clicked_from_detections

        seed_sigma = args.detector_sigma  # the points as detected: a detector's error, not a click's
        sigmas = dict(DEFAULT_PIXEL_SIGMA_PX, none=seed_sigma, match=seed_sigma)
        clicked = clicked_from_detections(rig, read_detections(args.detections, pixel_origin=args.pixel_origin),
                                          scenes, refine=args.refine)
    else:
        sigmas = dict(DEFAULT_PIXEL_SIGMA_PX, none=args.pixel_sigma)  # --pixel-sigma: the clicks used as they are
        clicked = read_clicks(args.clicks, scenes)
        check_clicked(clicked, scenes)
    results = measure_clicks(rig, clicked, scenes, pixel_sigma=sigmas)
    write_table(args.out, results_columns(results, rules), overwrite=args.overwrite)
    print(results_table(results, rules))
    print(f"wrote {args.out}")
    if args.fish_table:
        path, left_out = write_fish_table(args.fish_table, records(results), overwrite=args.overwrite)
        print(f"wrote {path} (the fish-measurement tools' layout{f'; {left_out} heights or planes left out' if left_out else ''})")
    return 0


def add_triangulate(sub) -> None:
    pairs = options.parser()
    pairs.add_argument("--pairs", required=True, help="CSV with columns xl, yl, xr, yr: ORIGINAL pixels (OpenCV)")
    options.command(sub, "triangulate", "pixel pairs (CSV xl,yl,xr,yr) -> X,Y,Z (m, left camera) with sigma "
                                        "(pixel noise + the calibration's covariance)",
                    cmd_triangulate, options.rig(), pairs,
                    options.pixel_sigma("pixel noise of the matches (px, default 0.3)"),
                    *options.outputs("output CSV", "replace an existing output"))


def add_measure(sub) -> None:
    inputs = options.parser()
    inputs.add_argument("--points", help="CSV with columns xl1, yl1, xr1, yr1, xl2, yl2, xr2, yr2 (the two ends, "
                                         "ORIGINAL pixels)")
    inputs.add_argument("--clicks", help="instead: a clicks CSV (lengths and heights, refined on the images; see "
                                         "docs/file-formats.md), with --sets")
    inputs.add_argument("--detections", help="instead: a detector's boxes or keypoints (COCO JSON or CSV; see "
                                             "docs/measurements.md) as length seeds, with --sets")
    inputs.add_argument("--sets", nargs="+", metavar="NAME=FOLDER",
                        help="the stereo sets the clicks' 'set' column names, or the detections' images are in")
    seeds = options.parser()
    seeds.add_argument("--refine", choices=("match", "corner", "none"), default="match",
                       help="detections: how each seed point is refined (match: the right point matched along the "
                            "exact epipolar curve; corner: both onto the nearest checker corner; default match)")
    seeds.add_argument("--detector-sigma", type=float, default=1.0,
                       help="detections: pixel noise of a detected point not refined onto a corner (px, default 1)")
    seeds.add_argument("--pixel-origin", choices=("centre", "corner"), default="centre",
                       help="detections: (0, 0) is the centre of the top-left pixel (default, OpenCV) or its "
                            "top-left corner")
    quality = options.parser()
    defaults = QualityRules()
    for name, unit, what in (("max_sigma_pct", "%%", "sigma as a share of a length"),  # %% : argparse %-formats help
                             ("max_range_m", "m", "range from the left camera"),
                             ("max_gap_mm", "mm", "ray gap of a point"),
                             ("max_obliquity_deg", "deg", "turn from facing the cameras"),
                             ("max_reprojection_px", "px", "reprojection error of a point")):
        quality.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(defaults, name),
                             help=f"quality rule: largest {what} ({unit}, default {getattr(defaults, name):g}; 0: off)")
    quality.add_argument("--fish-table", help="also write the lengths in the fish-measurement tools' column layout "
                                              "(CSV; docs/measurements.md)")
    options.command(sub, "measure", "points clicked or detected in both images -> lengths and heights (mm) with "
                                    "sigma and quality, as a field dataset (CSV)",
                    cmd_measure, options.rig(), inputs, seeds, quality,
                    options.pixel_sigma("pixel noise of the clicks as clicked (px, default 0.3; with --clicks, points "
                                        "refined onto a corner count 0.03 px and matched ones 0.15 px)"),
                    *options.outputs("output CSV", "replace an existing output"))
