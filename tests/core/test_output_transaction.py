"""Output folders written as one step (io.files.folder_transaction): the earlier outputs or the new
ones, never a mix, after an error, an interrupt or a kill at any moment; no temporary folder left
after the next run; a folder the product did not write is never replaced."""

import hashlib
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.errors import UWStereoError
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.io.files import MANIFEST, OutputExistsError, check_output_folder, folder_transaction

SAMPLE = REPO / "sample_projects" / "flat_port_pair"


def listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_a_finished_block_replaces_an_error_keeps(tmp_path):
    out = tmp_path / "out"
    with folder_transaction(out, job="test") as work:
        (work / "a.txt").write_text("first")
    assert listing(out) == [MANIFEST, "a.txt"] and json.loads((out / MANIFEST).read_text())["job"] == "test"
    with pytest.raises(OutputExistsError, match="already exists with earlier outputs"):
        with folder_transaction(out):
            pass
    for error in (ValueError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(error)):
            with folder_transaction(out, overwrite=True) as work:
                (work / "b.txt").write_text("second")
                raise error
        assert listing(out) == [MANIFEST, "a.txt"]
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left
    with folder_transaction(out, overwrite=True) as work:
        (work / "b.txt").write_text("second")
    assert listing(out) == [MANIFEST, "b.txt"] and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_folder_of_other_files_is_never_replaced(tmp_path):
    out = tmp_path / "photos"
    out.mkdir()
    (out / "dive.png").write_bytes(b"not ours")
    with pytest.raises(OutputExistsError, match="nothing in it is replaced"):
        with folder_transaction(out, overwrite=True):
            pass
    assert listing(out) == ["dive.png"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(UWStereoError, match="is a file"):
        check_output_folder(tmp_path / "file", overwrite=True)


def test_what_a_killed_job_left_is_cleaned_or_put_back(tmp_path):
    dead = 2 ** 22 + 12345  # no such process
    out = tmp_path / "out"
    old = tmp_path / f".out.old-{dead}"  # killed between setting the old outputs aside and the new in place
    old.mkdir()
    (old / MANIFEST).write_text("{}")
    (old / "a.txt").write_text("old")
    (tmp_path / f".out.partial-{dead}").mkdir()  # killed while writing
    check_output_folder(out, overwrite=True)
    assert (out / "a.txt").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    old.mkdir()  # killed after the new took its place: the old one is dropped
    check_output_folder(out, overwrite=True)
    assert (out / "a.txt").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _correct(rig_file, out, near):
    return [sys.executable, "-m", "uw_stereo_addon", "correct", "--rig", str(rig_file), "--set", str(SAMPLE / "bar"),
            "--range", str(near), "3", "--out", str(out), "--overwrite"]


def _digests(out) -> dict:
    """{file: SHA-1} of a correction's outputs (correction.json, which holds a timing, left out)."""
    return {name: hashlib.sha1((out / name).read_bytes()).hexdigest() for name in listing(out)
            if (out / name).is_file() and name not in (MANIFEST, "correction.json")}


def _state(out, references: dict) -> str:
    """'old' or 'new': the one whose every file ``out`` holds, byte for byte (a mix fails)."""
    found = _digests(out)
    near = json.loads((out / "correction.json").read_text())["depth_range_m"][0]
    state = {0.5: "old", 0.6: "new"}[near]
    assert (out / MANIFEST).is_file() and found == references[state], (state, found)
    return state


def test_kills_leave_the_old_outputs_or_the_new_never_a_mix(tmp_path):
    """12 kills (SIGKILL, SIGTERM, SIGINT) at seeded moments of a `correct --overwrite` over a
    finished earlier output: each leaves it whole (old or new), never a traceback; a SIGTERM or SIGINT
    in the work exits 130 with nothing left beside it; after the next run nothing is left beside it."""
    rig_file = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"]).save_json(
        tmp_path / "rig.json")
    references = {}
    for state, near in (("new", 0.6), ("old", 0.5)):  # the two finished outputs, the second one left as "out"
        out = tmp_path / "out"
        done = subprocess.run(_correct(rig_file, out, near), cwd=REPO, capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr
        references[state] = _digests(out)
    assert references["old"].keys() == references["new"].keys()
    assert all(references["old"][k] != references["new"][k] for k in references["old"])  # every file tells them apart
    rng = np.random.default_rng(20)
    seen = set()
    for k in range(12):
        how = (signal.SIGKILL, signal.SIGTERM, signal.SIGINT)[k % 3]
        before = _state(out, references)
        proc = subprocess.Popen(_correct(rig_file, out, 0.6 if before == "old" else 0.5), cwd=REPO,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        proc.stdout.readline()  # the command has started (its first line; the interpreter's start-up is not ours)
        time.sleep(float(rng.uniform(0.0, 2.0)))
        proc.send_signal(how)
        _, err = proc.communicate(timeout=60)
        after = _state(out, references)  # whole: old or new
        seen.add((before, after))
        if proc.returncode == 130:  # interrupted in the work: it cleaned up at once
            assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "rig.json"]
        # 0: it had finished; -signal: the signal came while the interpreter ended, after the work
        assert proc.returncode in (0, 130, -how) and "Traceback" not in err, (proc.returncode, err)
    last = subprocess.run(_correct(rig_file, out, 0.6), cwd=REPO, capture_output=True, text=True, check=False)
    assert last.returncode == 0, last.stderr
    assert _state(out, references) == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["out", "rig.json"]
    assert any(b == a for b, a in seen), seen  # some kills hit the work: the old outputs stayed whole
