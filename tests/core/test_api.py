"""The public API: the script documented in docs/api.md runs as written on the bundled sample, and
every error class of the core is exported and derives from UWStereoError."""

import inspect
import json
import os
import pkgutil
import re
import subprocess
import sys
from importlib import import_module

import pytest
from conftest import REPO

import uw_stereo_addon as uws

SAMPLE = REPO / "sample_projects" / "flat_port_pair"


def documented_script() -> str:
    blocks = re.findall(r"```python\n(.*?)```", (REPO / "docs" / "api.md").read_text(), flags=re.S)
    assert blocks, "docs/api.md has no python block"
    return blocks[0]


def test_the_documented_script_is_short():
    assert len([line for line in documented_script().splitlines() if line.strip()]) <= 25


@pytest.mark.slow
def test_the_documented_script_does_a_whole_job(tmp_path):
    script = tmp_path / "job.py"
    script.write_text(documented_script())
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, str(script), str(SAMPLE), str(out)], cwd=REPO, capture_output=True,
                         text=True, timeout=900, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert run.returncode == 0, run.stderr[-3000:]
    # the measured bar against the truth of the render (truth.json was written from the Cycles scene)
    name, value, sigma = re.match(r"(.+): ([\d.]+) \+- ([\d.]+) mm", run.stdout.strip().splitlines()[-1]).groups()
    truth = json.loads((SAMPLE / "truth.json").read_text())["measurements"][name]["value_mm"]
    assert abs(float(value) - truth) < max(3 * float(sigma), 0.002 * truth), (value, sigma, truth)
    assert uws.StereoRig.load_json(out / "calibration" / "rig.json").baseline_m > 0
    assert (out / "rectified" / "correction.json").is_file()
    points, faces = uws.read_ply(out / "surface.ply")
    assert len(points) > 1000 and len(faces) > 1000


def test_every_core_error_is_exported_and_derives_from_the_base():
    defined = {}
    for info in pkgutil.walk_packages(uws.__path__, "uw_stereo_addon."):
        if info.name.endswith("__main__"):
            continue
        module = import_module(info.name)
        defined.update({name: cls for name, cls in vars(module).items() if inspect.isclass(cls)
                        and issubclass(cls, Exception) and cls.__module__ == module.__name__})
    assert defined, "no error classes found"
    assert set(defined) <= set(uws.__all__), set(defined) - set(uws.__all__)
    assert all(issubclass(cls, uws.UWStereoError) for cls in defined.values())
    assert all(getattr(uws, name) is cls for name, cls in defined.items())


def test_all_names_resolve():
    assert all(hasattr(uws, name) for name in uws.__all__)
