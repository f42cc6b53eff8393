"""The survey job: every pair's work (survey.pairs.process_pair) as a task on a Dask cluster, then
the survey's tables. A local cluster of one single-threaded worker process per core by default;
``scheduler`` sends the same tasks to a running Dask scheduler (a cluster on SLURM or PBS through
dask-jobqueue, docs/surveys.md), whose workers must see the survey folder and ``out`` at the same
paths (shared storage).

Resumable: ``out``/survey_manifest.json names the survey (its fingerprint: calibration, sets,
settings); a pair whose summary JSON exists is finished and skipped on a rerun, so a job killed at
any moment loses nothing it finished. ``out`` then holds measurements.csv (every measurement, in
set and pair order: the field dataset), pairs.csv (a line per pair) and summary.md; with
survey.json's ``model``, model/<set>/ (survey.model: each set's pairs in one model, their surfaces
merged and fused in Z-up world; "joined": model/all_sets/, all sets in one), made here once the
pairs are done.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import signal
import threading
import time
import traceback
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..io.files import OutputExistsError, atomic_write_text, prepare_output_folder
from ..io.tables import write_table
from ..measurement.dataset import Record, write_dataset
from .folder import Survey, SurveyError
from .pairs import is_done, pair_outputs, process_pair

MANIFEST = "survey_manifest.json"
WORKER_MEMORY = "2GiB"  # per worker: one pair's images, maps and surface (800x600: ~0.3 GB; 4000x3000: ~1.5 GB)


def run_survey(survey: Survey, out, *, scheduler: str | None = None, workers: int | None = None,
               overwrite: bool = False, progress=print) -> dict:
    """Run every unfinished pair of ``survey`` into ``out`` and write its tables; returns
    {"pairs", "done_before", "failed", "seconds", "measurements", "models"} (each set's model.json,
    with survey.json's ``model``). ``progress(str)`` hears each
    finished pair with the count, the rate and the time left."""
    out = Path(out)
    # every input checked before any work: the sets, their sizes, the detections (those in a video's
    # frames once the frames exist)
    (replace(survey, detections=None) if survey.videos else survey).tasks()
    _claim(out, survey, overwrite)
    tasks = survey.tasks(_frames(survey, out, progress))
    if not tasks:
        raise SurveyError(f"{survey.folder}: the survey's sets hold no pairs")
    todo = [t for t in tasks if not is_done(out, t)]
    progress(f"survey {survey.name}: {len(tasks)} pairs, {len(tasks) - len(todo)} finished before, "
             f"{len(todo)} to do")
    t0 = time.perf_counter()
    if todo:
        _run_tasks(todo, out, scheduler, workers, progress, t0)
    summaries = [json.loads(pair_outputs(out, t)[1].read_text(encoding="utf-8")) for t in tasks]
    models = []
    if survey.model:
        from .model import set_models

        models = set_models(survey, out, tasks, progress)
    result = _tables(survey, out, summaries, models)
    result.update(pairs=len(tasks), done_before=len(tasks) - len(todo), seconds=time.perf_counter() - t0)
    return result


def _frames(survey: Survey, out: Path, progress) -> dict:
    """{video name: its frame pairs' stereo set}: each video pair extracted into ``out``/frames/<name>
    as one step (kept from an earlier run when complete)."""
    from ..imaging.video import extract_pairs, flash_offset
    from ..io.files import MANIFEST as FINISHED
    from ..io.files import folder_transaction

    frames = {}
    for v in survey.videos:
        folder = out / "frames" / v.name
        frames[v.name] = folder
        if (folder / FINISHED).is_file():
            continue
        frame_map, offset, how = None, v.offset, f"frame offset {v.offset:+d}"
        if v.audio is not None:
            from ..imaging.audio import sound_sync

            frame_map, how = sound_sync(v.left, v.right, left_audio=v.audio[0], right_audio=v.audio[1])
        elif v.flash:
            offset = flash_offset(v.left, v.right)
            how = f"frame offset {offset:+d} (from the flash)"
        prepare_output_folder(folder.parent)
        with folder_transaction(folder, job="video-frames") as work:
            names = extract_pairs(v.left, v.right, work, offset=offset, step=v.step, max_pairs=v.max_pairs,
                                  frame_map=frame_map)
        progress(f"video {v.name}: {len(names)} frame pairs, every {v.step} frames; {how}")
    return frames


def _claim(out: Path, survey: Survey, overwrite: bool) -> None:
    """``out`` for this survey: new or empty, or this survey's earlier (maybe unfinished) output,
    or with ``overwrite`` another survey's output, cleared."""
    import shutil

    manifest = {"kind": "uw_stereo.survey_output", "survey": survey.fingerprint()}
    if out.is_dir() and any(out.iterdir()):
        try:
            earlier = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise OutputExistsError(f"{out}: already exists and is not a survey's output folder; choose a new or "
                                    f"empty folder (nothing in it is replaced)") from None
        if earlier.get("survey") == manifest["survey"]:
            return  # the same survey: go on where it stopped
        if not overwrite:
            raise OutputExistsError(f"{out}: already exists with the outputs of another survey (or of other "
                                    f"settings); choose another folder or allow overwriting")
        shutil.rmtree(out)
    prepare_output_folder(out)
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=1) + "\n", overwrite=True)


class _DaskCancelNoise(logging.Filter):
    """Drops tornado's log of one known distributed bug (2026.11): a Ctrl-C that lands in
    ``distributed.utils.sync`` before its future exists makes the loop's ``cancel`` callback raise
    NameError, logged with its traceback although the interrupt itself is handled cleanly."""

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        if not isinstance(error, NameError) or error.__traceback__ is None:
            return True
        last = traceback.extract_tb(error.__traceback__)[-1]
        return not (last.name == "cancel" and Path(last.filename).match("*/distributed/utils.py"))


def _run_tasks(todo, out: Path, scheduler, workers, progress, t0: float) -> None:
    noise = _DaskCancelNoise()
    logging.getLogger("tornado.application").addFilter(noise)
    try:
        _run_on_dask(todo, out, scheduler, workers, progress, t0)
    finally:
        logging.getLogger("tornado.application").removeFilter(noise)


def _run_on_dask(todo, out: Path, scheduler, workers, progress, t0: float) -> None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        # the workers log only CRITICAL: a pair that fails comes back through its future (and is reported
        # per pair), while their ERROR logs are the connection tracebacks of a job being stopped
        with _signals_held() as held:  # a cluster half started cannot be closed cleanly: start it whole
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, memory_limit=WORKER_MEMORY,
                                   dashboard_address=None, silence_logs=logging.CRITICAL)
        if held:
            cluster.close()
            raise KeyboardInterrupt
    elif workers is not None:
        raise SurveyError("--workers is for the local cluster; a scheduler's cluster has its own workers")
    try:
        client = Client(cluster if cluster is not None else scheduler, timeout="30s")
    except OSError as e:
        if cluster is not None:
            cluster.close()
        raise SurveyError(f"cannot reach the Dask scheduler {scheduler} ({e})") from None
    futures = []
    try:
        futures = client.map(process_pair, todo, out=str(out), pure=False, key=[f"pair-{t.set}-{t.stem}" for t in todo])
        for done, future in enumerate(as_completed(futures), start=1):
            summary = future.result()
            rate = done / max(time.perf_counter() - t0, 1e-9)
            left = (len(todo) - done) / rate
            note = f": {summary['error']}" if "error" in summary else ""
            progress(f"pair {done}/{len(todo)} {summary['set']}/{summary['pair']}{note}; {rate:.2f} pairs/s, "
                     f"{_duration(left)} left")
    except BaseException:
        client.cancel(futures)  # Ctrl-C, SIGTERM, a lost scheduler: the finished pairs stay finished
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@contextlib.contextmanager
def _signals_held():
    """Ctrl-C and SIGTERM held while the block runs (in the main thread): yields the list of those
    that came, for the caller to act on once the block is done."""
    held = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    previous = {sig: signal.signal(sig, lambda signum, frame: held.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield held
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    m, s = divmod(round(seconds), 60)
    return f"{m // 60} h {m % 60:02d} min" if m >= 60 else f"{m} min {s:02d} s"


def _tables(survey: Survey, out: Path, summaries: list[dict], models: list[dict]) -> dict:
    """measurements.csv, pairs.csv and summary.md of the finished pairs (and the sets' ``models``)."""
    measured = [Record(**{k: (np.nan if v is None else v) for k, v in m.items()})
                for s in summaries for m in s.get("measurements", [])]
    write_dataset(out / "measurements.csv", measured, survey.quality, overwrite=True)
    failed = [s for s in summaries if "error" in s]
    columns = {"set": [s["set"] for s in summaries], "pair": [s["pair"] for s in summaries],
               "points": [s.get("points", 0) for s in summaries], "triangles": [s.get("triangles", 0) for s in summaries],
               "near_m": [s.get("near_m", np.nan) for s in summaries], "far_m": [s.get("far_m", np.nan) for s in summaries],
               "gap_median_mm": [s.get("gap_median_mm", np.nan) for s in summaries],
               "measurements": [len(s.get("measurements", [])) for s in summaries],
               "error": [s.get("error", "") for s in summaries]}
    write_table(out / "pairs.csv", {k: np.array(v, dtype=object) for k, v in columns.items()}, overwrite=True)
    lines = [f"# survey {survey.name}", "",
             f"{len(summaries)} pairs in {len(survey.sets)} set(s), {len(failed)} failed; "
             f"{sum(s.get('points', 0) for s in summaries)} surface points; {len(measured)} measurements "
             f"({sum(bool(survey.quality.failures(r)) for r in measured)} fail the quality rules)"]
    lines += [f"- failed: {s['set']}/{s['pair']}: {s['error']}" for s in failed]
    for m in models:
        what = "model of all sets" if survey.model == "joined" else f"model of set {m['set']}"
        if "error" in m:
            lines.append(f"- {what}: none ({m['error']})")
        else:
            lines.append(f"- {what}: {len(m['registered'])} of {m['pairs']} pairs registered "
                         f"(reference {m['reference_pair']}), {m['merged_points']} surface points merged, RMS "
                         f"{m['adjusted_rms_px']:.3f} px: model/{m['set']}/")
            lines += [f"  - not registered: {p}" for p in m["not_registered"]]
    atomic_write_text(out / "summary.md", "\n".join(lines) + "\n", overwrite=True)
    return {"failed": len(failed), "measurements": len(measured), "models": models}

