"""``run PROJECT``: the main job on a project folder (project.json): calibrate, correct, measure."""

from __future__ import annotations

from pathlib import Path

from . import options


def cmd_run(args) -> int:
    from ..project.config import load_project
    from ..project.job import run_project

    project = load_project(args.project)
    out = Path(args.out) if args.out else Path("runs") / project.folder.resolve().name
    print(f"project {project.name} ({project.folder}) -> {out}", flush=True)
    result = run_project(project, out, overwrite=args.overwrite, processes=args.processes,
                         progress=lambda msg: print(msg, flush=True))
    print()
    print(result["table"])
    surfaces = f", {out}/surfaces" if result["surfaces"] else ""
    print(f"\nwrote {out}/calibration (rig.json, report.md), {out}/rectified{surfaces}, {out}/measurements.csv and "
          f"{out}/summary.md; the report {out}/report.html")
    return 0


def add_run(sub) -> None:
    folder = options.parser()
    folder.add_argument("project", help="project folder, e.g. sample_projects/flat_port_pair")
    options.command(sub, "run", "the main job on a project folder (project.json): calibrate, correct, measure",
                    cmd_run, folder, options.out("output folder (default runs/<project folder name>)", required=False),
                    options.processes(), options.overwrite("replace the outputs of an earlier run"))
