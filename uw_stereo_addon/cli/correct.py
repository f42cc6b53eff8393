"""``correct``: corrected and rectified images of one pair or a whole set (the originals untouched),
with the correction's residual maps."""

from __future__ import annotations

from ..errors import UWStereoError
from . import options


def cmd_correct(args) -> int:
    from ..geometry.rig import StereoRig
    from ..imaging.imagesets import open_stereo_set, single_pair
    from ..io.files import folder_transaction
    from ..rectification.images import correct_set

    if args.set and (args.left or args.right):
        raise UWStereoError("give either --set FOLDER or --left and --right image files, not both")
    options.refuse_out_over_inputs(args.out, args.rig, args.set, args.left, args.right)
    rig = StereoRig.load_json(args.rig)
    if args.set:
        stereo_set = open_stereo_set(args.set, args.pattern)
    elif args.left and args.right:
        stereo_set = single_pair(args.left, args.right)
    else:
        raise UWStereoError("give either --set FOLDER or both --left and --right image files")
    near, far = args.range
    print(f"{len(stereo_set)} pair(s), {stereo_set.image_size[0]}x{stereo_set.image_size[1]} px, distance range "
          f"{near:g}-{far:g} m, virtual centre {args.centre}", flush=True)
    with folder_transaction(args.out, overwrite=args.overwrite, job="correct") as out:  # all pairs, or none
        summary = correct_set(rig, stereo_set, out, depth_range_m=args.range, centre=args.centre, alpha=args.alpha,
                              progress=lambda k, n, name: print(f"pair {k}/{n}: {name}", flush=True))
    print(f"maps built in {summary['maps_seconds']:.2f} s; exact at {summary['reference_depth_m']:.3f} m")
    for side, r in summary["residual_px"].items():
        print(f"  {side}: residual over {near:g}-{far:g} m: max {r['max_px']:.3f} px, 95% {r['p95_px']:.3f} px")
    print(f"wrote {len(summary['pairs_written'])} rectified pair(s), rectification.json, residuals.png and "
          f"preview.png to {args.out}")
    return 0


def add_correct(sub) -> None:
    virtual = options.parser()
    virtual.add_argument("--centre", choices=("best-fit", "camera"), default="best-fit",
                         help="virtual pinhole centre: best fit to the rays in water (default), or the camera's "
                              "(the reference-distance correction of [1], docs/references.md)")
    virtual.add_argument("--alpha", type=float, default=0.0,
                         help="0: only valid pixels in the rectified images; 1: every original pixel kept")
    options.command(sub, "correct", "corrected + rectified images of a pair or a set (originals untouched)",
                    cmd_correct, options.rig("the underwater calibration (rig JSON from calibrate)"),
                    *options.stereo_set(required=False),
                    options.left_right("one left image (with --right) instead of a set", "one right image (with --left)",
                                       required=False),
                    options.depth_range("working distance range (m) the correction is balanced for (default 0.5 4)"),
                    virtual, *options.outputs("output folder (not an input folder)", "replace existing outputs"))
