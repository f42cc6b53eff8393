"""``survey FOLDER``: every pair of a survey (survey.json) on a Dask cluster: dense surfaces and the
measurements of a detector's seeds per pair, resumable, then the survey's tables (and, with
survey.json's "model", one model of each set, or of all sets joined, with its surfaces merged and
fused)."""

from __future__ import annotations

from pathlib import Path

from . import options


def cmd_survey(args) -> int:
    from ..survey.folder import load_survey
    from ..survey.job import run_survey

    survey = load_survey(args.survey)
    out = Path(args.out) if args.out else Path("runs") / survey.folder.resolve().name
    where = f"the Dask scheduler {args.scheduler}" if args.scheduler else \
        f"a local cluster of {args.workers or 'one worker per core'}"
    print(f"survey {survey.name} ({survey.folder}) -> {out}, on {where}", flush=True)
    result = run_survey(survey, out, scheduler=args.scheduler, workers=args.workers, overwrite=args.overwrite,
                        progress=lambda msg: print(msg, flush=True))
    print(f"{result['pairs']} pairs ({result['done_before']} finished before), {result['failed']} failed, "
          f"{result['measurements']} measurements in {result['seconds']:.1f} s; wrote {out}/pairs/, "
          f"{out}/measurements.csv, {out}/pairs.csv and {out}/summary.md"
          + (f"; the sets' models in {out}/model/" if any("error" not in m for m in result["models"]) else ""))
    return 0


def add_survey(sub) -> None:
    folder = options.parser()
    folder.add_argument("survey", help="survey folder (survey.json, the calibration, the stereo sets)")
    engine = options.parser()
    engine.add_argument("--scheduler", metavar="ADDRESS",
                        help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a local cluster)")
    engine.add_argument("--workers", type=int,
                        help="local cluster: worker processes (default: one per core)")
    options.command(sub, "survey", "every pair of a survey on Dask (local or a cluster): surfaces, measurements; "
                                   "resumable", cmd_survey, folder, engine,
                    options.out("output folder (default runs/<survey folder name>); a rerun goes on where it "
                                "stopped", required=False),
                    options.overwrite("replace the outputs of another survey or other settings"))
