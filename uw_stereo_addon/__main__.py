"""Command line of the uw-stereo core: ``python -m uw_stereo_addon <command> ...``.

Commands:

- ``run PROJECT``: the main job on a project folder: calibrate, correct, measure the clicked
  lengths and heights, print the table (against ground truth where the project has it);
- ``refraction-table RIG.json``: that table for any rig file;
- ``export-yaml RIG.json OUT.yaml``: the pinhole parts as an OpenCV FileStorage YAML;
- ``water-index``: refractive index of water from temperature, salinity and wavelength;
- ``calibrate``: in-air and underwater refractive calibration from two stereo sets, with a report;
- ``correct``: corrected and rectified images of one pair or a whole set, with the residual maps;
- ``triangulate``: pixel pairs (CSV) -> 3-D points with sigma and quality (CSV);
- ``measure``: pairs of points clicked in both images (CSV) -> lengths with sigma (CSV);
- ``reconstruct``: the dense surface of one pair as a PLY mesh;
- ``sfm``: several pairs of a set into one model (COLMAP on the rectified images, exact points);
- ``video-frames``: frame pairs of two videos (offset given or found from a flash) -> a stereo set.

Errors in the input are reported in one line on stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .errors import UWStereoError
from .geometry.ports import water_index
from .geometry.refraction_table import format_table, points_at_depth, refraction_table
from .geometry.rig import StereoRig, describe_camera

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
    from .project.config import load_project
    from .project.job import run_project

    project = load_project(args.project)
    out = Path(args.out) if args.out else Path("runs") / project.folder.resolve().name
    print(f"project {project.name} ({project.folder}) -> {out}", flush=True)
    result = run_project(project, out, overwrite=args.overwrite, processes=args.processes,
                         progress=lambda msg: print(msg, flush=True))
    print()
    print(result["table"])
    surfaces = f", {out}/surfaces" if result["surfaces"] else ""
    print(f"\nwrote {out}/calibration (rig.json, report.md), {out}/rectified{surfaces}, {out}/measurements.csv and "
          f"{out}/summary.md")
    return 0


def cmd_refraction_table(args) -> int:
    rig = StereoRig.load_json(args.rig)
    print(f"rig {args.rig}: baseline {rig.baseline_m * 1e3:.1f} mm")
    for name, cam in (("left", rig.left), ("right", rig.right)):
        print("  " + describe_camera(name, cam))
        print(f"    exact model round trip project(backproject(px)) over the image at 0.2-20 m: "
              f"max {_round_trip_px(cam):.2e} px")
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


def _stereo_set(folder: str, pattern: str | None):
    from .imaging.imagesets import pair_by_pattern, read_stereo_set

    if pattern:
        left_glob, _, right_glob = pattern.partition(",")
        return pair_by_pattern(folder, left_glob, right_glob)
    return read_stereo_set(folder)


def cmd_calibrate(args) -> int:
    from .calibration.pipeline import calibrate_sets, write_outcome
    from .calibration.refractive import HousingFacts
    from .imaging.targets import parse_target

    if args.n_water is not None:
        n_water = args.n_water
    else:
        n_water = water_index(args.temperature, args.salinity, args.wavelength)
    guess = [v * 1e-3 for v in args.port_distance_mm]
    facts = tuple(HousingFacts(glass_thickness_m=t * 1e-3, n_glass=n, n_water=n_water, initial_distance_m=g)
                  for t, n, g in zip(args.glass_thickness_mm, args.n_glass, guess))
    target = parse_target(args.target)
    air_target = parse_target(args.air_target) if args.air_target else target
    air_set, water_set = _stereo_set(args.air, args.pattern), _stereo_set(args.water, args.pattern)
    print(f"in air: {len(air_set)} pairs, underwater: {len(water_set)} pairs, {air_set.image_size[0]}x"
          f"{air_set.image_size[1]} px, target {target.spec}, n_water {n_water:.5f}", flush=True)
    if (args.scene is None) != (args.baseline_mm is None):
        raise UWStereoError("baseline (c) needs both --scene (a stereo set of a textured scene) and --baseline-mm")
    scene_set = _stereo_set(args.scene, args.pattern) if args.scene else None
    outcome = calibrate_sets(air_set, water_set, target, facts, air_target=air_target, estimate_water=args.estimate_water,
                             free_extrinsics=args.free_extrinsics, joint=not args.two_step,
                             processes=args.processes, scene_set=scene_set,
                             baseline_m=args.baseline_mm * 1e-3 if args.baseline_mm else None)
    write_outcome(outcome, args.out, facts, overwrite=args.overwrite)
    r, a = outcome.refractive, outcome.air
    print(f"in air: RMS {a.rms_left_px:.3f} / {a.rms_right_px:.3f} px (left / right), baseline {a.baseline_m * 1e3:.2f} mm")
    base = f"; pinhole baseline (a): RMS {outcome.baseline.rms_stereo_px:.3f} px" if outcome.baseline else ""
    print(f"underwater: RMS {r.rms_px:.3f} px{base}")
    if outcome.selfcal is not None:
        c = outcome.selfcal
        print(f"self-calibration (c): {c.pairs_used} pairs, {c.points} scene points, RMS {c.rms_px:.3f} px, "
              f"f {c.parameters['left.f']:.1f} / {c.parameters['right.f']:.1f} px")
    for side in ("left", "right"):
        d, sd = r.parameters[f"{side}.interface_distance_m"]
        tilt, st = r.parameters[f"{side}.tilt_deg"]
        print(f"  {side} port: d = {d * 1e3:.2f} +- {sd * 1e3:.2f} mm, tilt = {tilt:.3f} +- {st:.3f} deg")
    if "n_water" in r.parameters:
        print(f"  n_water = {r.parameters['n_water'][0]:.5f} +- {r.parameters['n_water'][1]:.5f}")
    for w in r.warnings:
        print(f"warning: {w}")
    print(f"wrote {Path(args.out) / 'rig.json'} and the report {Path(args.out) / 'report.md'}")
    return 0


def cmd_correct(args) -> int:
    from .imaging.imagesets import single_pair
    from .rectification.images import correct_set

    rig = StereoRig.load_json(args.rig)
    if args.set:
        stereo_set = _stereo_set(args.set, args.pattern)
    elif args.left and args.right:
        stereo_set = single_pair(args.left, args.right)
    else:
        raise UWStereoError("give either --set FOLDER or both --left and --right image files")
    print(f"{len(stereo_set)} pair(s), {stereo_set.image_size[0]}x{stereo_set.image_size[1]} px, distance range "
          f"{args.range[0]:g}-{args.range[1]:g} m, virtual centre {args.centre}", flush=True)
    summary = correct_set(rig, stereo_set, args.out, depth_range_m=args.range, centre=args.centre, alpha=args.alpha,
                          overwrite=args.overwrite,
                          progress=lambda k, n, name: print(f"pair {k}/{n}: {name}", flush=True))
    print(f"maps built in {summary['maps_seconds']:.2f} s; exact at {summary['reference_depth_m']:.3f} m")
    for side, r in summary["residual_px"].items():
        print(f"  {side}: residual over {args.range[0]:g}-{args.range[1]:g} m: max {r['max_px']:.3f} px, "
              f"95% {r['p95_px']:.3f} px")
    print(f"wrote {len(summary['pairs_written'])} rectified pair(s), rectification.json, residuals.png and "
          f"preview.png to {args.out}")
    return 0


PAIR_COLUMNS = ("xl", "yl", "xr", "yr")


def cmd_triangulate(args) -> int:
    from .io.tables import read_columns, write_table
    from .reconstruction.triangulation import triangulate
    from .reconstruction.uncertainty import calibration_sigma

    rig = StereoRig.load_json(args.rig)
    c = read_columns(args.pairs, PAIR_COLUMNS)
    tri = triangulate(rig, np.column_stack([c["xl"], c["yl"]]), np.column_stack([c["xr"], c["yr"]]),
                      pixel_sigma=args.pixel_sigma)
    sig = np.sqrt(np.diagonal(tri.covariance, axis1=1, axis2=2))
    # the calibration's share, where the rig carries its covariance (per coordinate, added in quadrature)
    left_px, right_px = np.column_stack([c["xl"], c["yl"]]), np.column_stack([c["xr"], c["yr"]])
    sig_cal = calibration_sigma(rig, lambda r: triangulate(r, left_px, right_px).points)
    if sig_cal is not None:
        sig = np.sqrt(sig**2 + sig_cal**2)
    out = dict(c)
    out.update({"X_m": tri.points[:, 0], "Y_m": tri.points[:, 1], "Z_m": tri.points[:, 2],
                "sigma_X_m": sig[:, 0], "sigma_Y_m": sig[:, 1], "sigma_Z_m": sig[:, 2],
                "gap_mm": tri.gap * 1e3, "reprojection_px": tri.reprojection_px, "valid": tri.valid.astype(int)})
    write_table(args.out, out, overwrite=args.overwrite)
    share = "pixel noise and calibration" if sig_cal is not None else "pixel noise only (the rig has no covariance)"
    print(f"{int(tri.valid.sum())} of {len(tri.valid)} pairs triangulated (left camera frame, m; sigmas: {share}); "
          f"wrote {args.out}")
    if not tri.valid.all():
        print(f"warning: {int((~tri.valid).sum())} pair(s) do not triangulate in front of both cameras (valid 0)")
    return 0


def cmd_measure_clicks(args) -> int:
    from .io.tables import write_table
    from .project.clicks import check_clicked, read_clicks
    from .project.config import DEFAULT_PIXEL_SIGMA_PX
    from .project.results import measure_clicks, results_columns, results_table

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


def cmd_measure(args) -> int:
    from .io.tables import read_columns, write_table
    from .measurement.measures import MeasurementError, measure_polyline

    if (args.points is None) == (args.clicks is None):
        raise UWStereoError("give either --points (end pairs) or --clicks (a clicks CSV, with --sets)")
    if args.clicks:
        return cmd_measure_clicks(args)
    rig = StereoRig.load_json(args.rig)
    names = tuple(f"{k}{i}" for i in (1, 2) for k in PAIR_COLUMNS)
    c = read_columns(args.points, names)
    rows = {k: [] for k in ("length_mm", "sigma_mm", "sigma_pixels_mm", "sigma_calibration_mm", "range_m",
                            "gap_mm", "reprojection_px")}
    for i in range(len(c["xl1"])):
        left = [[c["xl1"][i], c["yl1"][i]], [c["xl2"][i], c["yl2"][i]]]
        right = [[c["xr1"][i], c["yr1"][i]], [c["xr2"][i], c["yr2"][i]]]
        try:
            m = measure_polyline(rig, left, right, pixel_sigma=args.pixel_sigma)
        except MeasurementError as e:
            raise MeasurementError(f"{args.points}: row {i + 1}: {e}") from None
        for k, v in (("length_mm", m.length_m * 1e3), ("sigma_mm", m.sigma_m * 1e3),
                     ("sigma_pixels_mm", m.sigma_pixels_m * 1e3),
                     ("sigma_calibration_mm", np.nan if m.sigma_calibration_m is None else m.sigma_calibration_m * 1e3),
                     ("range_m", float(np.mean(m.range_m))), ("gap_mm", m.max_gap_m * 1e3),
                     ("reprojection_px", m.max_reprojection_px)):
            rows[k].append(v)
    out = dict(c)
    out.update({k: np.array(v) for k, v in rows.items()})
    write_table(args.out, out, overwrite=args.overwrite)
    for i, (L, s, r) in enumerate(zip(rows["length_mm"], rows["sigma_mm"], rows["range_m"]), start=1):
        print(f"{i}: {L:.2f} +- {s:.2f} mm at {r:.2f} m")
    print(f"wrote {args.out}")
    return 0


def cmd_reconstruct(args) -> int:
    from .imaging.imagesets import load_grey, single_pair
    from .io.ply import write_ply
    from .reconstruction.dense import reconstruct_pair
    from .rectification.correction import rectify
    from .rectification.images import StereoMaps

    rig = StereoRig.load_json(args.rig)
    pair = single_pair(args.left, args.right)
    if tuple(pair.image_size) != tuple(rig.left.image_size):
        raise UWStereoError(f"the images are {pair.image_size[0]}x{pair.image_size[1]} px, the calibration is for "
                            f"{rig.left.image_size[0]}x{rig.left.image_size[1]} px")
    rectification = rectify(rig, args.range)
    surface = reconstruct_pair(rectification, StereoMaps(rectification), load_grey(args.left), load_grey(args.right),
                               step_px=args.step, block_px=args.block, max_gap_mm=args.max_gap_mm)
    write_ply(args.out, surface.points, surface.grey, surface.faces, overwrite=args.overwrite)
    z = surface.points[:, 2]
    print(f"{len(surface.points)} points, {len(surface.faces)} triangles at {z.min():.2f}-{z.max():.2f} m "
          f"(disparities {surface.disparities[0]}-{surface.disparities[1]} px searched); ray gap median "
          f"{np.median(surface.gap_m) * 1e3:.2f} mm; wrote {args.out}")
    return 0


def cmd_sfm(args) -> int:
    import json

    from .io.files import OutputExistsError, atomic_write_text
    from .io.ply import write_ply
    from .reconstruction.sfm import reconstruct_set

    rig = StereoRig.load_json(args.rig)
    stereo_set = _stereo_set(args.set, args.pattern)
    out = Path(args.out)
    outputs = [out / "points.ply", out / "poses.json"] + ([out / "colmap"] if args.keep_colmap else [])
    if not args.overwrite and any(p.exists() for p in outputs):
        raise OutputExistsError(f"{out}: earlier outputs exist (points.ply, poses.json or colmap/); choose another "
                                f"folder or pass --overwrite")
    out.mkdir(parents=True, exist_ok=True)
    if args.keep_colmap and (out / "colmap").exists():
        import shutil

        shutil.rmtree(out / "colmap")
    print(f"{len(stereo_set)} pairs, distance range {args.range[0]:g}-{args.range[1]:g} m", flush=True)
    model = reconstruct_set(rig, stereo_set, args.range, work_dir=out / "colmap" if args.keep_colmap else None,
                            progress=lambda msg: print(msg, flush=True))
    write_ply(out / "points.ply", model.points, model.grey, overwrite=args.overwrite)
    poses = {"schema_version": 1, "kind": "uw_stereo.sfm_poses", "reference_pair": model.reference,
             "frame": "metres, the reference pair's left camera frame",
             "left_from_reference": {k: v.tolist() for k, v in model.left_from_reference.items()},
             "points": len(model.points), "colmap_rms_px": model.colmap_rms_px}
    atomic_write_text(out / "poses.json", json.dumps(poses, indent=1) + "\n", overwrite=args.overwrite)
    print(f"{len(model.left_from_reference)} of {len(stereo_set)} pairs registered, {len(model.points)} points "
          f"(COLMAP RMS {model.colmap_rms_px:.3f} px; ray gap median {np.median(model.gap_m) * 1e3:.2f} mm), "
          f"reference pair {model.reference}; wrote {out / 'points.ply'} and {out / 'poses.json'}")
    return 0


def cmd_video_frames(args) -> int:
    from .imaging.video import extract_pairs, flash_offset

    offset = flash_offset(args.left, args.right) if args.flash else args.offset
    print(f"frame offset {offset:+d}" + (" (found from the flash)" if args.flash else ""), flush=True)
    names = extract_pairs(args.left, args.right, args.out, offset=offset, step=args.step, max_pairs=args.max_pairs,
                          overwrite=args.overwrite)
    print(f"wrote {len(names)} frame pairs to {Path(args.out) / 'left'} and {Path(args.out) / 'right'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m uw_stereo_addon", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="the main job on a project folder (project.json): calibrate, correct, measure")
    p.add_argument("project", help="project folder, e.g. sample_projects/flat_port_pair")
    p.add_argument("--out", help="output folder (default runs/<project folder name>)")
    p.add_argument("--processes", type=int, default=2, help="detection worker processes")
    p.add_argument("--overwrite", action="store_true", help="replace the outputs of an earlier run")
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

    p = sub.add_parser("calibrate", help="in-air + underwater refractive calibration of a stereo rig")
    p.add_argument("--air", required=True, help="in-air stereo set (folder with left/ and right/)")
    p.add_argument("--water", required=True, help="underwater stereo set (folder with left/ and right/)")
    p.add_argument("--pattern", help="pair files in one folder by globs instead, e.g. 'left*,right*'")
    p.add_argument("--target", required=True, help="target spec, e.g. chessboard:9x6:40")
    p.add_argument("--air-target", help="the in-air set's target when it differs (e.g. a chessboard in air, a "
                                        "two-plane target underwater for a single-image calibration)")
    p.add_argument("--glass-thickness-mm", type=float, nargs=2, required=True, metavar=("LEFT", "RIGHT"))
    p.add_argument("--n-glass", type=float, nargs=2, required=True, metavar=("LEFT", "RIGHT"),
                   help="glass (or acrylic) index of each port")
    p.add_argument("--port-distance-mm", type=float, nargs=2, default=[30.0, 30.0], metavar=("LEFT", "RIGHT"),
                   help="first guess of lens centre to inner glass (default 30 mm; any sensible value works)")
    p.add_argument("--n-water", type=float, help="water index (else from --temperature/--salinity/--wavelength)")
    p.add_argument("--temperature", type=float, default=15.0, help="degC, for the water index")
    p.add_argument("--salinity", type=float, default=35.0, help="psu, for the water index (0: fresh water)")
    p.add_argument("--wavelength", type=float, default=550.0, help="nm, for the water index")
    p.add_argument("--estimate-water", action="store_true", help="estimate the water index too")
    p.add_argument("--free-extrinsics", action="store_true",
                   help="re-estimate R, T underwater (when the cameras may have moved in their housings)")
    p.add_argument("--two-step", action="store_true",
                   help="keep the in-air calibration fixed underwater (seed 000's method); default: adjust "
                        "intrinsics, extrinsics and housings jointly from the in-air and underwater images")
    p.add_argument("--scene", help="baseline (c): a stereo set of a textured scene underwater, for self-calibration "
                                   "(with --baseline-mm)")
    p.add_argument("--baseline-mm", type=float, help="baseline (c): the measured distance between the camera centres")
    p.add_argument("--processes", type=int, default=2, help="detection worker processes")
    p.add_argument("--out", required=True, help="output folder: rig.json, rig_opencv.yaml, report.*")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("correct", help="corrected + rectified images of a pair or a set (originals untouched)")
    p.add_argument("--rig", required=True, help="the underwater calibration (rig JSON from calibrate)")
    p.add_argument("--set", help="stereo set folder (left/ and right/, or one folder with --pattern)")
    p.add_argument("--pattern", help="pair files in one folder by globs, e.g. 'left*,right*'")
    p.add_argument("--left", help="one left image (with --right) instead of a set")
    p.add_argument("--right", help="one right image (with --left)")
    p.add_argument("--range", type=float, nargs=2, default=[0.5, 4.0], metavar=("NEAR", "FAR"),
                   help="working distance range (m) the correction is balanced for (default 0.5 4)")
    p.add_argument("--centre", choices=("best-fit", "camera"), default="best-fit",
                   help="virtual pinhole centre: best fit to the rays in water (default), or the camera's "
                        "(seed 000's reference-distance correction)")
    p.add_argument("--alpha", type=float, default=0.0,
                   help="0: only valid pixels in the rectified images; 1: every original pixel kept")
    p.add_argument("--out", required=True, help="output folder (not an input folder)")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.set_defaults(func=cmd_correct)

    p = sub.add_parser("triangulate", help="pixel pairs (CSV xl,yl,xr,yr) -> X,Y,Z (m, left camera) with sigma "
                                          "(pixel noise + the calibration's covariance)")
    p.add_argument("--rig", required=True, help="the underwater calibration (rig JSON)")
    p.add_argument("--pairs", required=True, help="CSV with columns xl, yl, xr, yr: ORIGINAL pixels (OpenCV)")
    p.add_argument("--pixel-sigma", type=float, default=0.3, help="pixel noise of the matches (px, default 0.3)")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(func=cmd_triangulate)

    p = sub.add_parser("measure", help="point pairs clicked in both images (CSV) -> lengths (mm) with sigma")
    p.add_argument("--rig", required=True, help="the underwater calibration (rig JSON)")
    p.add_argument("--points", help="CSV with columns xl1, yl1, xr1, yr1, xl2, yl2, xr2, yr2 (the two ends, ORIGINAL "
                                    "pixels)")
    p.add_argument("--clicks", help="instead: a clicks CSV (lengths and heights, refined on the images; see "
                                    "docs/file-formats.md), with --sets")
    p.add_argument("--sets", nargs="+", metavar="NAME=FOLDER", help="the stereo sets the clicks' 'set' column names")
    p.add_argument("--pixel-sigma", type=float, default=0.3,
                   help="pixel noise of the clicks as clicked (px, default 0.3; with --clicks, points refined onto a "
                        "corner count 0.03 px and matched ones 0.15 px)")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(func=cmd_measure)

    p = sub.add_parser("reconstruct", help="dense surface of one pair (semi-global matching on the rectified "
                                           "pair, exact refractive triangulation) -> PLY mesh")
    p.add_argument("--rig", required=True, help="the underwater calibration (rig JSON)")
    p.add_argument("--left", required=True, help="left ORIGINAL image")
    p.add_argument("--right", required=True, help="right ORIGINAL image")
    p.add_argument("--range", type=float, nargs=2, default=[0.5, 4.0], metavar=("NEAR", "FAR"),
                   help="distance range of the scene (m): sets the disparity search; narrower is better")
    p.add_argument("--step", type=int, default=2, help="a point every STEP rectified pixels (default 2)")
    p.add_argument("--block", type=int, default=5, help="matching block size, odd (px, default 5)")
    p.add_argument("--max-gap-mm", type=float, default=2.0, help="drop points whose rays pass farther apart")
    p.add_argument("--out", required=True, help="output .ply (metres, left camera frame)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(func=cmd_reconstruct)

    p = sub.add_parser("sfm", help="several pairs into one model: COLMAP on the rectified images with the rig "
                                   "known, points triangulated exactly -> PLY + poses")
    p.add_argument("--rig", required=True, help="the underwater calibration (rig JSON)")
    p.add_argument("--set", required=True, help="stereo set folder (left/ and right/, or one folder with --pattern)")
    p.add_argument("--pattern", help="pair files in one folder by globs, e.g. 'left*,right*'")
    p.add_argument("--range", type=float, nargs=2, default=[0.5, 4.0], metavar=("NEAR", "FAR"),
                   help="distance range of the scene (m), for the rectification")
    p.add_argument("--keep-colmap", action="store_true", help="keep COLMAP's workspace in OUT/colmap")
    p.add_argument("--out", required=True, help="output folder: points.ply, poses.json")
    p.add_argument("--overwrite", action="store_true", help="replace earlier outputs")
    p.set_defaults(func=cmd_sfm)

    p = sub.add_parser("video-frames", help="frame pairs of two synchronised videos -> a stereo set folder")
    p.add_argument("--left", required=True, help="left video file")
    p.add_argument("--right", required=True, help="right video file")
    p.add_argument("--offset", type=int, default=0, help="right frame number minus left frame number (default 0)")
    p.add_argument("--flash", action="store_true", help="find the offset from a flash both cameras saw")
    p.add_argument("--step", type=int, default=25, help="every Nth frame (default 25)")
    p.add_argument("--max-pairs", type=int, help="stop after this many pairs")
    p.add_argument("--out", required=True, help="output stereo set folder (left/, right/)")
    p.add_argument("--overwrite", action="store_true", help="replace existing frames")
    p.set_defaults(func=cmd_video_frames)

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
