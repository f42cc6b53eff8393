"""Killed at a random moment (seeded SIGKILL, SIGTERM or SIGINT), ``calibrate`` and ``video-frames``
running with --overwrite over a finished earlier output (other settings) leave the old finished
output or the new one, byte for byte (files holding timings compared by name), never a mix; a rerun
succeeds and leaves no ``.partial-``/``.old-`` sibling and no temporary file. scripts/kill_probe.py
runs more kills over all five folder-writing commands.

UW_KILL_TEST_BROKEN=1 runs the CLI with a non-transactional folder_transaction (the outputs written
straight into --out): these tests must then fail, which shows they can."""

import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
from conftest import REPO

from uw_stereo_addon.io.files import MANIFEST

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
HOUSING = ("--target", "chessboard:9x6:60", "--glass-thickness-mm", "8", "25", "--n-glass", "1.492", "1.517")
TEMP_NAME = re.compile(r"(\.tmp$)|(\.part$)|(^tmp[a-z0-9_]{6,}$)|(\.partial-\d+$)|(\.old-\d+$)")

#: a folder_transaction that is not one: clears --out and writes straight into it
BROKEN = """
import contextlib, shutil, pathlib, sys
import uw_stereo_addon.io.files as files
@contextlib.contextmanager
def folder_transaction(out, *, overwrite=False, job=""):
    out = pathlib.Path(out)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    yield out
    (out / files.MANIFEST).write_text('{"kind": "uw_stereo.output", "job": "%s"}\\n' % job)
files.folder_transaction = folder_transaction
files.check_output_folder = lambda out, overwrite: (pathlib.Path(out).parent, pathlib.Path(out).name)
from uw_stereo_addon.cli import main
sys.exit(main())
"""


def command_line(args):
    if os.environ.get("UW_KILL_TEST_BROKEN") == "1":
        return [sys.executable, "-c", BROKEN, *map(str, args)]
    return [sys.executable, "-m", "uw_stereo_addon", *map(str, args)]


def cli(args):
    return subprocess.run(command_line(args), cwd=REPO, capture_output=True, text=True, check=False, timeout=300)


def tree(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def same(a, b, volatile):
    return a.keys() == b.keys() and all(a[k] == b[k] for k in a if k not in volatile)


def finished(args, out):
    t0 = time.perf_counter()
    done = cli([*args, "--out", out])
    assert done.returncode == 0, done.stderr
    return tree(out), time.perf_counter() - t0


def fake_old(new_folder, old_folder):
    """An earlier finished output: the new one with every file changed (a mix then shows file by file)."""
    shutil.copytree(new_folder, old_folder)
    for p in old_folder.rglob("*"):
        if p.is_file() and p.name != MANIFEST:
            p.write_bytes(p.read_bytes() + b"\n(old)\n")
    return tree(old_folder)


def kill_and_check(tmp_path, new_args, kills, seed, old_args=None):
    """``kills`` seeded signals at random moments of ``new_args --overwrite`` over the old finished
    output (of ``old_args``, else a changed copy of the new one); judged once the rerun has shown
    which files hold timings (those that differ between two runs of the same settings)."""
    new, seconds = finished(new_args, tmp_path / "ref_new")
    old = finished(old_args, tmp_path / "ref_old")[0] if old_args else fake_old(tmp_path / "ref_new",
                                                                                 tmp_path / "ref_old")
    out = tmp_path / "out"
    rng = random.Random(seed)
    seen = []
    for i in range(kills):
        shutil.rmtree(out, ignore_errors=True)  # the old finished output (a set-aside one is put back first)
        if not any(tmp_path.glob(".out.old-*")):
            shutil.copytree(tmp_path / "ref_old", out)
        how = rng.choice((signal.SIGKILL, signal.SIGTERM, signal.SIGINT))
        delay = rng.uniform(0.6, 0.95 * seconds)
        proc = subprocess.Popen(command_line([*new_args, "--out", out, "--overwrite"]), cwd=REPO,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(how)
        _, err = proc.communicate(timeout=120)
        what = f"kill {i}: {how.name} at {delay:.1f} s of {seconds:.1f}"
        assert "Traceback" not in err, (what, err)
        if how != signal.SIGKILL:
            assert proc.returncode in (0, 130), (what, proc.returncode, err)
        aside = any(tmp_path.glob(".out.old-*"))
        seen.append((what, tree(out) if out.exists() else "set aside" if aside else "gone"))
    done = cli([*new_args, "--out", out, "--overwrite"])
    assert done.returncode == 0, done.stderr
    again = tree(out)
    volatile = {k for k in new if new[k] != again.get(k)}  # timings
    assert again.keys() == new.keys() and len(volatile) <= 3, volatile
    states = []
    for what, now in seen:
        state = now if isinstance(now, str) else ("old" if same(now, old, volatile) else
                                                  "new" if same(now, new, volatile) else "mixed")
        assert state in ("old", "new", "set aside"), (what, state)
        states.append(state)
    left = [str(p) for p in out.rglob("*") if TEMP_NAME.search(p.name)]
    left += [p.name for p in tmp_path.iterdir() if p.name.startswith(".out.")]
    assert left == [], left
    return states


def test_calibrate_killed_leaves_the_old_or_the_new_outputs(tmp_path):
    sets = tmp_path / "sets"
    for name, count in (("air", 6), ("water", 6)):
        for side in ("left", "right"):
            (sets / name / side).mkdir(parents=True)
            for p in sorted((SAMPLE / name / side).glob("*.png"))[:count]:
                shutil.copy(p, sets / name / side / p.name)
    cal = ("calibrate", "--air", sets / "air", "--water", sets / "water", *HOUSING)
    kill_and_check(tmp_path, cal, kills=3, seed=20)


def test_video_frames_killed_leaves_the_old_or_the_new_frames(tmp_path):
    rng = np.random.default_rng(0)
    for side in ("left", "right"):
        writer = cv2.VideoWriter(str(tmp_path / f"{side}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 25, (320, 240))
        for _ in range(80):
            writer.write(rng.integers(0, 255, (240, 320, 3), dtype=np.uint8))
        writer.release()
    vid = ("video-frames", "--left", tmp_path / "left.avi", "--right", tmp_path / "right.avi")
    kill_and_check(tmp_path, (*vid, "--step", "1"), kills=4, seed=21, old_args=(*vid, "--step", "7"))

