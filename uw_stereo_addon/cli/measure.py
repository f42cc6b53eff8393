"""``triangulate`` (pixel pairs -> 3-D points with sigma) and ``measure`` (end pairs, or a clicks
CSV, -> lengths with sigma): CSV in, CSV out; millimetres in the length columns."""

from __future__ import annotations

from pathlib import Path

from ..errors import UWStereoError
from . import options

PAIR_COLUMNS = ("xl", "yl", "xr", "yr")


def cmd_triangulate(args) -> int:
    import numpy as np

    from ..geometry.rig import StereoRig
    from ..io.tables import read_columns, write_table
    from ..reconstruction.triangulation import point_sigma, triangulate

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
    if (args.points is None) == (args.clicks is None):
        raise UWStereoError("give either --points (end pairs) or --clicks (a clicks CSV, with --sets)")
    return _measure_clicks(args) if args.clicks else _measure_points(args)


def _measure_points(args) -> int:
    import numpy as np

    from ..geometry.rig import StereoRig
    from ..io.tables import read_columns, write_table
    from ..measurement.measures import MeasurementError, measure_segments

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
    from ..geometry.rig import StereoRig
    from ..io.tables import write_table
    from ..project.clicks import check_clicked, read_clicks
    from ..project.config import DEFAULT_PIXEL_SIGMA_PX
    from ..project.results import measure_clicks, results_columns, results_table

    rig = StereoRig.load_json(args.rig)
    scenes = {}
    for item in args.sets or []:
        name, sep, folder = item.partition("=")
        if not sep or not name or not folder:
            raise UWStereoError(f"--sets: expected NAME=FOLDER, got '{item}'")
        scenes[name] = Path(folder)
    sigmas = dict(DEFAULT_PIXEL_SIGMA_PX, none=args.pixel_sigma)  # --pixel-sigma: the clicks used as they are
    clicked = read_clicks(args.clicks, scenes)
    check_clicked(clicked, scenes)
    results = measure_clicks(rig, clicked, scenes, pixel_sigma=sigmas)
    write_table(args.out, results_columns(results), overwrite=args.overwrite)
    print(results_table(results))
    print(f"wrote {args.out}")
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
    inputs.add_argument("--sets", nargs="+", metavar="NAME=FOLDER",
                        help="the stereo sets the clicks' 'set' column names")
    options.command(sub, "measure", "point pairs clicked in both images (CSV) -> lengths (mm) with sigma",
                    cmd_measure, options.rig(), inputs,
                    options.pixel_sigma("pixel noise of the clicks as clicked (px, default 0.3; with --clicks, points "
                                        "refined onto a corner count 0.03 px and matched ones 0.15 px)"),
                    *options.outputs("output CSV", "replace an existing output"))
