"""``reconstruct`` (the dense surface of one pair as a PLY mesh) and ``sfm`` (several pairs of a set
into one model: COLMAP on the rectified images, points triangulated exactly)."""

from __future__ import annotations

from pathlib import Path

from . import options


def cmd_reconstruct(args) -> int:
    import numpy as np

    from ..errors import UWStereoError
    from ..geometry.rig import StereoRig
    from ..reconstruction.dense import reconstruct_files, vertical_residual_px, write_surface

    if args.watertight and args.max_error_mm is not None:
        raise UWStereoError("--watertight and --max-error-mm: choose one (the Poisson mesh has its own resolution)")
    if args.max_error_mm is not None and not args.max_error_mm > 0:
        raise UWStereoError(f"--max-error-mm: expected a positive distance, got {args.max_error_mm:g}")
    rig = StereoRig.load_json(args.rig)
    surface, rectification = reconstruct_files(rig, args.left, args.right, args.range, step_px=args.step,
                                               block_px=args.block, max_gap_m=args.max_gap_mm * 1e-3,
                                               refine=not args.no_refine)
    if args.watertight:
        from ..io.ply import write_ply
        from ..reconstruction.meshing import watertight

        points, faces, grey = watertight(surface)
        write_ply(args.out, points, grey, faces, overwrite=args.overwrite)
        print(f"watertight (Poisson) mesh: {len(points)} vertices, {len(faces)} triangles")
    elif args.max_error_mm is not None:
        from ..io.ply import write_ply
        from ..reconstruction.decimation import decimate_within

        light = decimate_within(surface.points, surface.faces, args.max_error_mm * 1e-3)
        sigma = light.mean_of(surface.sigma_m) if surface.refined.any() else None  # the mean of each vertex's own
        write_ply(args.out, light.points, np.round(light.mean_of(surface.grey)).astype(np.uint8), light.faces,
                  sigma=sigma, overwrite=args.overwrite)
        print(f"decimated to {len(light.points)} vertices and {len(light.faces)} triangles (cubes of "
              f"{light.cell_m * 1e3:.2f} mm): every point of the surface within {light.max_off_surface_m * 1e3:.2f} "
              f"mm of the lighter surface ({light.max_error_m * 1e3:.2f} mm of the vertex that replaced it)")
    else:
        write_surface(args.out, surface, overwrite=args.overwrite)
    z = surface.points[:, 2]
    print(f"{len(surface.points)} points, {len(surface.faces)} triangles at {z.min():.2f}-{z.max():.2f} m "
          f"(rectified for {rectification.depth_range_m[0]:.2f}-{rectification.depth_range_m[1]:.2f} m, its rows "
          f"{np.median(vertical_residual_px(rectification, surface.points)):.3f} px apart in the median; disparities "
          f"{surface.disparities[0]}-{surface.disparities[1]} px searched); ray gap median "
          f"{np.median(surface.gap_m) * 1e3:.2f} mm{_sigma_note(surface)}; wrote {args.out}")
    return 0


def _sigma_note(surface) -> str:
    """'; 98.7 % refined, sigma median 0.12 mm' (nothing when no point was refined)."""
    median = surface.sigma_median_m()
    if median is None:
        return ""
    return f"; {100 * surface.refined.mean():.1f} % refined, sigma median {median * 1e3:.2f} mm"


def cmd_sfm(args) -> int:
    from ..geometry.rig import StereoRig
    from ..imaging.imagesets import open_stereo_set
    from ..io.files import check_output_folder, folder_transaction
    from ..reconstruction.sfm import prepare_model_folder, reconstruct_set, write_model

    rig = StereoRig.load_json(args.rig)
    stereo_set = open_stereo_set(args.set, args.pattern)
    check_output_folder(args.out, args.overwrite, "sfm")  # now, not after the minutes of matching
    print(f"{len(stereo_set)} pairs, distance range {args.range[0]:g}-{args.range[1]:g} m", flush=True)
    with folder_transaction(args.out, overwrite=args.overwrite, job="sfm") as out:  # all of the model, or none
        work_dir = prepare_model_folder(out, keep_colmap=args.keep_colmap)
        model = reconstruct_set(rig, stereo_set, args.range, work_dir=work_dir,
                                progress=lambda msg: print(msg, flush=True))
        write_model(model, out)
    points, poses = Path(args.out) / "points.ply", Path(args.out) / "poses.json"
    print(f"{len(model.left_from_reference)} of {len(stereo_set)} pairs registered, {len(model.points)} points "
          f"(COLMAP RMS {model.colmap_rms_px:.3f} px in the rectified views; exact adjustment RMS "
          f"{model.adjusted_rms_px:.3f} px in the original images), "
          f"reference pair {model.reference}; wrote {points} and {poses}")
    return 0


def add_reconstruct(sub) -> None:
    matching = options.parser()
    matching.add_argument("--step", type=int, default=2, help="a point every STEP rectified pixels (default 2)")
    matching.add_argument("--block", type=int, default=5, help="matching block size, odd (px, default 5)")
    matching.add_argument("--max-gap-mm", type=float, default=2.0, help="drop points whose rays pass farther apart")
    matching.add_argument("--no-refine", action="store_true",
                          help="keep the matcher's points (faster; by default each point is refined in the original "
                               "images through the exact projection: about 5x more accurate)")
    matching.add_argument("--max-error-mm", type=float, default=None, metavar="MM",
                          help="write a lighter mesh: vertices merged (vertex clustering) as far as no point of the "
                               "surface lies farther than MM off the lighter surface; the error made is printed")
    matching.add_argument("--watertight", action="store_true",
                          help="write a watertight mesh instead (screened Poisson over the points and their normals: "
                               "holes filled where the surface continues; no per-vertex sigma)")
    options.command(sub, "reconstruct", "dense surface of one pair (semi-global matching on the rectified "
                                        "pair, exact refractive triangulation, photometric refinement) -> PLY mesh",
                    cmd_reconstruct, options.rig(),
                    options.left_right("left ORIGINAL image", "right ORIGINAL image", required=True),
                    options.depth_range("distance range of the scene (m): sets the disparity search; narrower is "
                                        "better"),
                    matching, *options.outputs("output .ply (metres, left camera frame)", "replace an existing output"))


def add_sfm(sub) -> None:
    colmap = options.parser()
    colmap.add_argument("--keep-colmap", action="store_true", help="keep COLMAP's workspace in OUT/colmap")
    options.command(sub, "sfm", "several pairs into one model: COLMAP on the rectified images with the rig "
                                "known, points triangulated exactly -> PLY + poses",
                    cmd_sfm, options.rig(), *options.stereo_set(required=True),
                    options.depth_range("distance range of the scene (m), for the rectification"), colmap,
                    *options.outputs("output folder: points.ply, poses.json", "replace earlier outputs"))
