"""Kill probe (issue 20): random SIGKILL/SIGTERM/SIGINT at seeded random moments during calibrate,
correct, video-frames, run and survey, each over a finished earlier output (other settings) with
--overwrite (survey: into its own folder, then a rerun without --overwrite). After each kill the
output folder must be the old finished output or the new one byte for byte (files holding timings
compared by name only), or, for survey, a resumable partial whose finished pairs are whole; after the
final rerun no ``.partial-``/``.old-`` siblings and no temporary files in the tree.

    .venv/bin/python scripts/kill_probe.py [-n 50] [--seed 0] [--only calibrate,correct] [--work DIR]

Kills are shared out over the commands by their cost (run and survey get few). Prints a table per
command: kills, outcomes, problems; exit 1 when any problem was found."""

from __future__ import annotations

import argparse
import json
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
SAMPLE = REPO / "sample_projects" / "flat_port_pair"
HOUSING = ("--target", "chessboard:9x6:60", "--glass-thickness-mm", "8", "25", "--n-glass", "1.492", "1.517")
SIGNALS = (signal.SIGKILL, signal.SIGTERM, signal.SIGINT)
SHARE = {"calibrate": 0.24, "correct": 0.24, "video-frames": 0.24, "run": 0.1, "survey": 0.18}
TEMP_NAME = re.compile(r"(^\..*\.(tmp|part)$)|(^tmp[a-z0-9_]{6,}$)|(\.partial-\d+$)|(\.old-\d+$)|(\.tmp$)")


def cli(args, **kw):
    return subprocess.run([sys.executable, "-m", "uw_stereo_addon", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, check=False, **kw)


def tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def stray(folder: Path) -> list[str]:
    """Temporary-looking names in the tree ``folder`` and ``.partial-``/``.old-`` siblings beside it."""
    found = [str(p) for p in folder.rglob("*") if TEMP_NAME.search(p.name)] if folder.is_dir() else []
    found += [str(p) for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}.")]
    return found


def same(a: dict, b: dict, volatile: set) -> bool:
    return a.keys() == b.keys() and all(a[k] == b[k] for k in a if k not in volatile)


def make_videos(root: Path, frames: int = 240) -> None:
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)
    for side in ("left", "right"):
        writer = cv2.VideoWriter(str(root / f"{side}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 480))
        for k in range(frames):
            writer.write(rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))
        writer.release()


def make_survey(root: Path, step: int) -> Path:
    from uw_stereo_addon.geometry.rig import StereoRig

    folder = root / f"survey{step}"
    folder.mkdir(exist_ok=True)
    for name in ("bar", "specimens"):
        if not (folder / name).exists():
            (folder / name).symlink_to(SAMPLE / name)
    StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"]).save_json(folder / "rig.json")
    shutil.copy(SAMPLE / "detections.json", folder / "detections.json")
    (folder / "survey.json").write_text(json.dumps({
        "kind": "uw_stereo.survey", "schema_version": 1, "name": "sample", "rig": "rig.json",
        "sets": ["bar", "specimens"], "range_m": [0.5, 3.5], "step_px": step,
        "detections": {"file": "detections.json", "refine": "corner"}}))
    return folder


def commands(root: Path) -> dict:
    """{command: (old args, new args given --out at the end)}: the old settings differ from the new."""
    from uw_stereo_addon.geometry.rig import StereoRig

    StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"]).save_json(root / "rig.json")
    make_videos(root)
    cal = ("calibrate", "--air", SAMPLE / "air", "--water", SAMPLE / "water", *HOUSING)
    cor = ("correct", "--rig", root / "rig.json", "--set", SAMPLE / "bar")
    vid = ("video-frames", "--left", root / "left.avi", "--right", root / "right.avi")
    return {"calibrate": ((*cal, "--n-water", "1.338"), (*cal, "--n-water", "1.341")),
            "correct": ((*cor, "--range", "0.5", "4"), (*cor, "--range", "0.5", "3")),
            "video-frames": ((*vid, "--step", "7"), (*vid, "--step", "2")),
            "run": (("run", SAMPLE), ("run", SAMPLE)),
            "survey": (("survey", make_survey(root, 8), "--workers", "2"),
                       ("survey", make_survey(root, 4), "--workers", "2"))}


def reference(args, out: Path) -> tuple[dict, float]:
    t0 = time.perf_counter()
    done = cli([*args, "--out", out])
    if done.returncode != 0:
        raise SystemExit(f"reference run failed: {' '.join(map(str, args))}\n{done.stderr}")
    return tree(out), time.perf_counter() - t0


def probe_folder_command(name, old_args, new_args, kills, rng, root):
    """Kills over an old finished output with --overwrite; the folder must be old or new after each."""
    work = root / name
    work.mkdir()
    old, _ = reference(old_args, work / "ref_old")
    new, seconds = reference(new_args, work / "ref_new")
    new2, _ = reference(new_args, work / "ref_new2")
    volatile = {k for k in new if new[k] != new2.get(k)}  # files holding timings (differ between two runs)
    out = work / "out"
    shutil.copytree(work / "ref_old", out)
    outcomes, problems = Counter(), []
    for i in range(kills):
        if out.is_dir() and same(tree(out), new, volatile):  # back to the old output, so each kill replaces it
            shutil.rmtree(out)
            shutil.copytree(work / "ref_old", out)
        how = rng.choice(SIGNALS)
        delay = rng.uniform(0.3, seconds * 0.9)
        proc = subprocess.Popen([sys.executable, "-m", "uw_stereo_addon", *map(str, new_args), "--out", str(out),
                                 "--overwrite"], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(how)
        _, err = proc.communicate(timeout=120)
        if "Traceback" in err:
            problems.append(f"kill {i} ({how.name} at {delay:.1f} s): traceback: {err[-300:]}")
        if how != signal.SIGKILL and proc.returncode not in (0, 130):
            early = " (in Python's start-up, before main() sets the SIGTERM handler)" if proc.returncode == -15 else ""
            problems.append(f"kill {i} ({how.name} at {delay:.1f} s): exit {proc.returncode}{early}: {err[-300:]}")
        if proc.returncode == 0:
            state = "finished before the signal"
            if not same(tree(out), new, volatile):
                problems.append(f"kill {i}: exit 0 but the folder is not the new output")
        elif not out.exists():
            aside = list(work.glob(".out.old-*"))
            state = "old set aside (put back on the next run)" if aside else "MISSING"
            if not aside:
                problems.append(f"kill {i} ({how.name} at {delay:.1f} s): the output folder is gone")
        else:
            now = tree(out)
            state = "old" if same(now, old, volatile) else "new" if same(now, new, volatile) else "MIXED"
            if state == "MIXED":
                problems.append(f"kill {i} ({how.name} at {delay:.1f} s): a mixed folder: "
                                f"{sorted(set(now) ^ set(new))[:5] or [k for k in now if now[k] != new.get(k)][:5]}")
        outcomes[f"{how.name}: {state}"] += 1
    done = cli([*new_args, "--out", out, "--overwrite"])
    if done.returncode != 0:
        problems.append(f"rerun: exit {done.returncode}: {done.stderr[-300:]}")
    elif not same(tree(out), new, volatile):
        problems.append("rerun: not the new output")
    problems += [f"after the rerun: left {p}" for p in stray(out)]
    return outcomes, problems, volatile


def probe_survey(old_args, new_args, kills, rng, root):
    """Kills of a survey writing its own folder (then of one over another survey's output with
    --overwrite, every third kill): after each the finished pairs are whole; the rerun without
    --overwrite finishes what is left and equals an uninterrupted run."""
    work = root / "survey"
    work.mkdir()
    new, seconds = reference(new_args, work / "ref_new")
    new2, _ = reference(new_args, work / "ref_new2")
    volatile = {k for k in new if new[k] != new2.get(k)}
    out = work / "out"
    outcomes, problems = Counter(), []
    for i in range(kills):
        over = i % 3 == 2
        if over:  # another survey's finished output to replace
            shutil.rmtree(out, ignore_errors=True)
            reference(old_args, out)
        how = rng.choice(SIGNALS)
        delay = rng.uniform(0.5, seconds)
        proc = subprocess.Popen([sys.executable, "-m", "uw_stereo_addon", *map(str, new_args), "--out", str(out),
                                 *(["--overwrite"] if over else [])], cwd=REPO, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(how)
        try:
            _, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            problems.append(f"kill {i}: {how.name} did not stop it within 120 s")
        if "Traceback" in err:
            problems.append(f"kill {i} ({how.name} at {delay:.1f} s): traceback: {err[-300:]}")
        now = tree(out) if out.is_dir() else {}
        broken = [k for k in now if k in new and k not in volatile and now[k] != new[k]
                  and k.startswith("pairs/")]
        finished = len(list(out.glob("pairs/*/*.json")))
        state = "finished" if proc.returncode == 0 else f"partial ({finished} pairs done)"
        if broken:
            problems.append(f"kill {i}: finished pairs not whole: {broken[:4]}")
            state = "BROKEN"
        outcomes[f"{how.name}{' (--overwrite)' if over else ''}: {state.split(' (')[0]}"] += 1
        done = cli([*new_args, "--out", out])  # the rerun without --overwrite resumes
        if done.returncode != 0:
            problems.append(f"kill {i}: rerun: exit {done.returncode}: {done.stderr[-300:]}")
        elif not same(tree(out), new, volatile):
            problems.append(f"kill {i}: rerun: not the output of an uninterrupted run "
                            f"({sorted(set(tree(out)) ^ set(new))[:4]})")
        problems += [f"kill {i}: after the rerun: left {p}" for p in stray(out)]
    return outcomes, problems, volatile


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=50, help="kills in all (default 50)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", help="comma-separated commands (default all five)")
    ap.add_argument("--work", help="work folder (default a temporary one, removed)")
    a = ap.parse_args(argv)
    names = a.only.split(",") if a.only else list(SHARE)
    share = sum(SHARE[n] for n in names)
    counts = {n: max(1, round(a.n * SHARE[n] / share)) for n in names}
    rng = random.Random(a.seed)
    root = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="kill_probe-"))
    root.mkdir(parents=True, exist_ok=True)
    cmds = commands(root)
    failed = False
    try:
        for name in names:
            t0 = time.perf_counter()
            old_args, new_args = cmds[name]
            if name == "survey":
                outcomes, problems, volatile = probe_survey(old_args, new_args, counts[name], rng, root)
            else:
                outcomes, problems, volatile = probe_folder_command(name, old_args, new_args, counts[name], rng, root)
            failed |= bool(problems)
            print(f"\n== {name}: {counts[name]} kills, {time.perf_counter() - t0:.0f} s; timing files compared by "
                  f"name only: {sorted(volatile) or 'none'}")
            for outcome, k in sorted(outcomes.items()):
                print(f"   {k:3d}  {outcome}")
            print(f"   problems: {len(problems)}")
            for p in problems:
                print(f"     - {p}")
            sys.stdout.flush()
    finally:
        if not a.work:
            shutil.rmtree(root, ignore_errors=True)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
