"""Render a synthetic stereo set through a virtual housing rig, headless.

    python scripts/render_stereo_set.py --rig RIG.json --target chessboard:9x6:40 --poses 12 \
        --near 1.0 --far 2.5 --out OUT_DIR [--scale 0.5] [--samples 16] [--device CPU|GPU|AUTO] \
        [--water] [--particles 2000] [--lit] [--blend OUT.blend] [--overwrite]

Runs with the bpy module (``.venv/bin/python scripts/render_stereo_set.py ...``) and inside Blender
(``blender -b --python scripts/render_stereo_set.py -- ...``); where the extension is not
installed it is enabled from this checkout. Writes OUT_DIR/left/*.png, OUT_DIR/right/*.png and
OUT_DIR/ground_truth.json, and (with --blend) the .blend holding the rig, target, poses and settings.
Given a .blend (``blender -b file.blend --python ...``) it works in that file; otherwise in an empty one.
The rig is read with the core that ships inside the extension (dev_blender.core), the operators' own.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rig", required=True, help="rig JSON file")
    p.add_argument("--target", default="chessboard:9x6:40", help="target spec (see the README)")
    p.add_argument("--poses", type=int, default=12)
    p.add_argument("--near", type=float, default=1.0, help="nearest target distance, m")
    p.add_argument("--far", type=float, default=2.5, help="farthest target distance, m")
    p.add_argument("--max-tilt", type=float, default=40.0, help="degrees")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scale", type=float, default=1.0, help="image scale of the rig (0.5: half size)")
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--device", default="CPU", choices=["CPU", "GPU", "AUTO"])
    p.add_argument("--water", action="store_true", help="absorbing, scattering water")
    p.add_argument("--particles", type=int, default=0, help="marine snow specks (with --water)")
    p.add_argument("--lit", action="store_true", help="diffuse target lit by a sun (default: emissive)")
    p.add_argument("--out", required=True, help="stereo-set folder to write")
    p.add_argument("--blend", help="also save the scene as this .blend")
    p.add_argument("--overwrite", action="store_true", help="replace existing images / .blend")
    return p.parse_args(argv)


def main(argv):
    args = parse_args(argv)
    import dev_blender

    bpy = dev_blender.import_bpy()
    if not bpy.data.filepath:  # no .blend given: start from an empty scene, not the default cube
        bpy.ops.wm.read_homefile(use_empty=True)
    if not hasattr(bpy.types.Scene, "uw_stereo"):  # the extension is not installed here
        dev_blender.enable_extension()
    core = dev_blender.core()
    StereoRig, UWStereoError = core.StereoRig, core.UWStereoError

    try:
        rig = StereoRig.load_json(args.rig)
        if args.scale != 1.0:
            rig = rig.scaled(args.scale)
    except UWStereoError as e:
        sys.exit(f"error: {e}")
    out = Path(args.out).resolve()
    blend = Path(args.blend).resolve() if args.blend else None
    if blend is not None and blend.exists() and not args.overwrite:
        sys.exit(f"error: {blend} already exists; pass --overwrite to replace it")
    out.mkdir(parents=True, exist_ok=True)
    try:
        rig_file = rig.save_json(out / "rig_rendered.json", overwrite=args.overwrite)
    except UWStereoError as e:
        sys.exit(f"error: {e}")
    ops, s = bpy.ops.uw_stereo, bpy.context.scene.uw_stereo
    try:
        ops.load_rig(filepath=str(rig_file), replace_existing=True)
        ops.build_rig(replace_existing=True)
        s.water_medium, s.particles, s.seed = args.water, args.particles, args.seed
        ops.set_water()
        s.target_spec, s.emissive_target = args.target, not args.lit
        ops.add_target(replace_existing=True)
        s.pose_count, s.depth_near, s.depth_far, s.max_tilt_deg = args.poses, args.near, args.far, args.max_tilt
        ops.generate_poses()
        s.samples, s.device, s.output_dir = args.samples, args.device, str(out)
        ops.render_set(overwrite=args.overwrite)
        if blend is not None:
            bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    except RuntimeError as e:  # an operator reported an error: its message, without a traceback
        sys.exit(f"error: {str(e).removeprefix('Error: ').strip()}")
    print(f"wrote {out}/left, {out}/right and {out}/ground_truth.json")


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(argv)
