"""Command line of the uw-stereo core: ``python -m uw_stereo_addon <command> ...``.

Commands (one module per group; the options they share are declared once, in options.py):

- ``run PROJECT`` (project.py): the main job on a project folder: calibrate, correct, measure the
  clicked lengths and heights, print the table (against ground truth where the project has it);
- ``refraction-table RIG.json``, ``export-yaml RIG.json OUT.yaml``, ``water-index`` (rig.py): the
  ports' image displacement over distance for any rig file; its pinhole parts as an OpenCV
  FileStorage YAML; the refractive index of water from temperature, salinity and wavelength;
- ``calibrate`` (calibrate.py): in-air and underwater refractive calibration from two stereo sets,
  with a report;
- ``correct`` (correct.py): corrected and rectified images of one pair or a whole set, with the
  residual maps;
- ``triangulate``, ``measure`` (measure.py): pixel pairs (CSV) -> 3-D points with sigma and
  quality (CSV); pairs of points clicked in both images (CSV) -> lengths with sigma (CSV);
- ``reconstruct``, ``sfm`` (reconstruct.py): the dense surface of one pair as a PLY mesh; several
  pairs of a set into one model (COLMAP on the rectified images, exact points);
- ``survey`` (survey.py): every pair of a survey folder on a Dask cluster (local by default):
  dense surfaces, the measurements of a detector's seeds, resumable; the survey's tables;
- ``video-frames`` (video.py): frame pairs of two videos (offset given or found from a flash) ->
  a stereo set;
- ``plan`` (plan.py): the predicted precision of calibrated or planned rigs over a working volume,
  side by side when several (plots, JSON, CSV);
- ``plan-calibration`` (plan_calibration.py): the housing parameters' sigmas a planned board set
  will give, and board distances and tilts that reach a target.

This is the top layer: it parses, calls the core and prints; no core module imports it. Errors in
the input are reported in one line on stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import os
import _thread
import signal
import sys
import tempfile
import threading
import traceback

from ..errors import UWStereoError
from . import calibrate, correct, measure, plan, plan_calibration, project, reconstruct, rig, survey, video

#: the subcommands in the order ``--help`` lists them
COMMANDS = (project.add_run, rig.add_refraction_table, rig.add_export_yaml, calibrate.add_calibrate,
            correct.add_correct, measure.add_triangulate, measure.add_measure, reconstruct.add_reconstruct,
            reconstruct.add_sfm, survey.add_survey, video.add_video_frames, plan.add_plan,
            plan_calibration.add_plan_calibration, rig.add_water_index)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command; each sets ``func``, the function that runs it."""
    parser = argparse.ArgumentParser(prog="python -m uw_stereo_addon", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def _terminated(signum, frame):
    raise KeyboardInterrupt  # SIGTERM ends a command the way Ctrl-C does


def _interrupt_again(hook_args) -> None:
    """sys.unraisablehook during a command: a Ctrl-C or SIGTERM that landed in a finaliser (e.g. a
    matplotlib weakref callback) would be printed as 'Exception ignored ... KeyboardInterrupt' and
    then lost; it is delivered again to the main thread from a helper thread (so that it lands after
    the finaliser has returned: 50 ms later), where main() ends the command cleanly."""
    if isinstance(hook_args.exc_value, KeyboardInterrupt):
        threading.Timer(0.05, _thread.interrupt_main).start()
        return
    sys.__unraisablehook__(hook_args)


def main(argv=None) -> int:
    """Run the command in ``argv`` (default: sys.argv[1:]). One error path for every command, each
    a single line on stderr: an error in the input -> ``error: ...``, exit status 2 (argparse's own
    usage errors also exit 2); Ctrl-C or SIGTERM -> ``interrupted: ...``, 130; anything else ->
    ``internal error: ...`` with the path of a log file holding the traceback, 1."""
    args = build_parser().parse_args(argv)
    unraisable = sys.unraisablehook
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminated)
        signal.signal(signal.SIGINT, signal.default_int_handler)  # (signals.quiet_start's until here)
        sys.unraisablehook = _interrupt_again
    try:
        return args.func(args)
    except UWStereoError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted: {args.command} stopped; files it had finished writing are kept, none is half-written",
              file=sys.stderr)
        return 130
    except Exception as e:  # a bug, not bad input: the traceback goes to a log file for the report
        fd, log = tempfile.mkstemp(prefix=f"uw-stereo-{args.command}-", suffix=".log")
        command = " ".join(sys.argv[1:] if argv is None else map(str, argv))
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(f"uw-stereo {command}\n\n{traceback.format_exc()}")
        print(f"internal error: {type(e).__name__}: {e} (the traceback is in {log}; please report it)", file=sys.stderr)
        return 1
    finally:
        sys.unraisablehook = unraisable
