"""The main job on a project folder, with the .blend: calibrate, correct, measure, and write
OUT/<project name>.blend holding the calibrated rig (cameras, glass ports, water), the scene sets'
images, every measurement in the Measure list with its 3-D polyline, the clicked points as the
mesh "UW Points", the dense surfaces of the sets the project names (collection "UW
Reconstruction") and the results as the Text "UW Stereo Summary".

    .venv/bin/python scripts/uw_job.py sample_projects/flat_port_pair [--out runs/flat_port_pair] [--overwrite]
    blender -b [file.blend] --python scripts/uw_job.py -- sample_projects/flat_port_pair [--out ...]

The numbers come from the same core as ``python -m uw_stereo_addon run`` (and are written to the
same files); the measurements are then made again by the extension's own operators from the
refined clicks, and the script checks that both agree. Given a .blend, it works in that file;
otherwise in an empty one. Exit status 2 with a one-line message on bad input.

Everything runs on the core that ships inside the extension (dev_blender.core), the operators' own.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dev_blender

if __name__ == "__mp_main__":  # a detection worker of the job (spawned: it runs this file first)
    dev_blender.import_shared_core()


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("project", help="project folder (holding project.json)")
    p.add_argument("--out", help="output folder (default runs/<project folder name>)")
    p.add_argument("--processes", type=int, default=2, help="detection worker processes")
    p.add_argument("--overwrite", action="store_true", help="replace the outputs of an earlier run")
    return p.parse_args(argv)


def _points_text(r) -> str:
    return "; ".join(" ".join(f"{v:.6f}" for v in (*a, *b)) for a, b in zip(r.left, r.right))


def fill_scene(bpy, project, out: Path, result) -> list[str]:
    """Rig, images, measurements (through the operators), points and summary into the open .blend;
    returns the disagreements between the operators and the core (empty when they agree)."""
    import numpy as np

    read_stereo_set = dev_blender.core("imaging.imagesets").read_stereo_set
    read_ply = dev_blender.core("io.ply").read_ply
    triangulate = dev_blender.core("reconstruction.triangulation").triangulate
    names, reconstruct_ops = dev_blender.operators("names"), dev_blender.operators("reconstruct_ops")

    ops, s = bpy.ops.uw_stereo, bpy.context.scene.uw_stereo
    ops.load_rig(filepath=str((out / "calibration" / "rig.json").resolve()), replace_existing=True)
    ops.build_rig(replace_existing=True)
    s.import_mode = 'FOLDERS'
    for folder in project.scenes.values():  # the pairs list keeps the last set; every set's images are loaded
        s.import_folder = str(folder.resolve())
        ops.import_set()
    disagreements, points = [], []
    rig = result["outcome"].refractive.rig
    for r in result["results"]:
        stereo_set = read_stereo_set(project.scenes[r.clicked.set])
        k = stereo_set.names.index(r.clicked.pair)
        op = ops.measure_length if r.clicked.kind == "length" else ops.measure_height
        try:
            op(left_image=str(stereo_set.left_paths[k]), right_image=str(stereo_set.right_paths[k]),
               points=_points_text(r), label=r.clicked.name,
               point_sigmas=" ".join(str(project.pixel_sigma_px[how]) for how in r.clicked.refine))
        except RuntimeError as e:  # the operator reported an error (e.g. rejected by the quality filter)
            disagreements.append(f"{r.clicked.name}: {str(e).strip()}")
            continue
        item = s.measurements[s.active_measurement]
        if abs(item.value_mm - r.value_mm) > 1e-4 or abs(item.sigma_mm - r.sigma_mm) > 1e-4:
            disagreements.append(f"{r.clicked.name}: operator {item.value_mm:.4f} +- {item.sigma_mm:.4f} mm, core "
                                 f"{r.value_mm:.4f} +- {r.sigma_mm:.4f} mm")
        points.append(triangulate(rig, r.left, r.right).points)
    if points:
        mesh = bpy.data.meshes.new(names.POINTS)
        mesh.from_pydata([tuple(map(float, p)) for p in np.concatenate(points)], [], [])
        obj = bpy.data.objects.new(names.POINTS, mesh)
        bpy.context.scene.collection.objects.link(obj)
        frame = bpy.data.objects.get(names.LEFT_FRAME)
        if frame is not None:
            obj.parent = frame
    for surface in result["surfaces"]:
        vertices, faces, sigma = read_ply(surface["path"], sigma=True)
        reconstruct_ops.add_surface(bpy.context.scene, names.surface(surface["set"], surface["pair"]),
                                    Path(surface["path"]), vertices, faces, sigma=sigma)
    if result["surfaces"]:  # one surface shown: each lies in its own pair's camera frame
        first = result["surfaces"][0]
        reconstruct_ops.show_surface(bpy.context.scene, names.surface(first["set"], first["pair"]))
    dev_blender.operators("texts").write_text(names.SUMMARY_TEXT, result["table"] + "\n")
    return disagreements


def main(argv) -> int:
    args = parse_args(argv)
    bpy = dev_blender.import_bpy()
    if not bpy.data.filepath:
        bpy.ops.wm.read_homefile(use_empty=True)
    if not hasattr(bpy.types.Scene, "uw_stereo"):
        dev_blender.enable_extension()
    dev_blender.share_core_with_workers()
    UWStereoError, config = dev_blender.core().UWStereoError, dev_blender.core("project.config")
    run_project = dev_blender.core("project.job").run_project

    try:
        project = config.load_project(args.project)
        out = Path(args.out) if args.out else Path("runs") / project.folder.resolve().name
        blend = (out / f"{project.name}.blend").resolve()
        dev_blender.core("io.files").check_output_folder(out, args.overwrite, "run")
        print(f"project {project.name} ({project.folder}) -> {out}", flush=True)
        result = run_project(project, out, overwrite=args.overwrite, processes=args.processes,
                             progress=lambda msg: print(msg, flush=True))
    except UWStereoError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    disagreements = fill_scene(bpy, project, out, result)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    print()
    print(result["table"])
    n = len(result["results"])
    print(f"\nBlender: {n - len(disagreements)} of {n} measurements made again by the extension's operators agree "
          f"with the core")
    for d in disagreements:
        print(f"warning: {d}")
    print(f"wrote {blend}, {out}/calibration, {out}/rectified, {out}/measurements.csv and {out}/summary.md")
    return 1 if disagreements else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]))
