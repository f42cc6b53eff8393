"""The command line: the main job on the sample project, the other commands, errors."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest
from conftest import REPO

SAMPLE = REPO / "sample_projects" / "flat_port_pair"


def cli(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "uw_stereo_addon", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True)


def test_refraction_table_of_the_sample_rig():
    out = cli("refraction-table", SAMPLE / "rig.json")
    assert out.returncode == 0, out.stderr
    assert "baseline 250.0 mm" in out.stdout
    assert out.stdout.count("round trip") == 2
    # the table: refraction moves points by ~100+ px; the pinhole fitted at 1.5 m is good only there
    rows = [line for line in out.stdout.splitlines() if line.startswith("| 1.50 |")]
    assert len(rows) == 2
    rows_far = [line for line in out.stdout.splitlines() if line.startswith("| 10.00 |")]
    mean_at_ref = float(rows[0].split("|")[3].split("/")[0])
    mean_far = float(rows_far[0].split("|")[3].split("/")[0])
    assert mean_far > 10 * mean_at_ref


def test_round_trip_figures_are_tiny():
    out = cli("refraction-table", SAMPLE / "rig.json")
    figures = [float(line.rsplit("max", 1)[1].split()[0]) for line in out.stdout.splitlines() if "round trip" in line]
    assert max(figures) < 1e-6


def test_export_yaml_and_refusal(tmp_path):
    out = cli("export-yaml", SAMPLE / "rig.json", tmp_path / "s.yaml")
    assert out.returncode == 0, out.stderr
    fs = cv2.FileStorage(str(tmp_path / "s.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("K1").mat().shape == (3, 3)
    fs.release()
    again = cli("export-yaml", SAMPLE / "rig.json", tmp_path / "s.yaml")
    assert again.returncode == 2 and "already exists" in again.stderr


def test_water_index_command():
    out = cli("water-index", "--temperature", "20", "--salinity", "0", "--wavelength", "589.3")
    assert out.returncode == 0 and abs(float(out.stdout) - 1.3330) < 2e-4


def test_errors_are_one_line(tmp_path):
    out = cli("run", tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().startswith("error:") and "no project.json" in out.stderr
    assert "Traceback" not in out.stderr
    (tmp_path / "rig.json").write_text("{}")
    out = cli("refraction-table", tmp_path / "rig.json")
    assert out.returncode == 2 and "schema_version: missing field" in out.stderr


def test_distances_inside_the_housing_are_refused():
    out = cli("refraction-table", SAMPLE / "rig.json", "--distances", "0.05", "1.0")
    assert out.returncode == 2 and "not beyond the port's outer glass surface" in out.stderr


def test_an_internal_error_is_one_line_with_its_traceback_in_a_log(monkeypatch, capsys):
    """A bug (not bad input) is one 'internal error' line, exit 1, the traceback in a log file."""
    from uw_stereo_addon import cli as cli_package
    from uw_stereo_addon.cli import rig as rig_commands

    def broken(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(rig_commands, "cmd_water_index", broken)
    assert cli_package.main(["water-index"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("internal error: ZeroDivisionError: a bug")
    log = Path(err.split("the traceback is in ")[1].split(";")[0])
    assert "Traceback" in log.read_text() and "broken" in log.read_text()
    log.unlink()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_is_one_line_and_stops_the_workers(tmp_path, signum):
    """Ctrl-C (to the whole process group, as a terminal sends it) or SIGTERM (to the command, as
    ``kill`` sends it) during the detection of a calibration (two worker processes): one line, exit
    130, no traceback from the command or its workers."""
    run = subprocess.Popen([sys.executable, "-m", "uw_stereo_addon", "calibrate", "--air", SAMPLE / "air", "--water",
                            SAMPLE / "water", "--target", "chessboard:9x6:60", "--glass-thickness-mm", "8", "25",
                            "--n-glass", "1.492", "1.517", "--out", tmp_path / "cal"], cwd=REPO,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(2.5)  # detection is under way (it takes about 8 s)
    if signum == signal.SIGINT:
        os.killpg(run.pid, signum)
    else:
        run.send_signal(signum)
    out, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    assert err.strip().startswith("interrupted: calibrate stopped") and "Traceback" not in err, err


def test_an_interrupt_lost_in_a_finaliser_is_delivered_again():
    """A Ctrl-C landing in a finaliser (a matplotlib weakref callback: seen once in CI's kill test)
    is not printed as 'Exception ignored ... Traceback' and lost: main()'s unraisable hook hands it
    back to the main thread, where the command then stops cleanly."""
    from uw_stereo_addon import cli

    class Finalised:
        def __del__(self):
            raise KeyboardInterrupt

    hook, handler = sys.unraisablehook, signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.unraisablehook = cli._interrupt_again
    try:
        with pytest.raises(KeyboardInterrupt):
            Finalised()
            t0 = time.monotonic()
            while time.monotonic() - t0 < 5.0:
                pass
    finally:
        sys.unraisablehook = hook
        signal.signal(signal.SIGINT, handler)
