"""The extension as it ships: the linux-x64 zip WITH its wheels (scripts/build_extension.py), installed
offline from the file into a fresh Blender user folder by a Python that cannot import cv2, scipy or
pycolmap, then a calibration (the calibrate operator, whose CLI subprocess must find the bundled
wheels) and a bar measurement checked against the sample's render truth.

How the packages are hidden: the child process runs in a "stripped" virtual environment, a
pyvenv.cfg over the same base interpreter whose site-packages holds links to every entry of this
environment's site-packages except cv2/, scipy/, pycolmap/, their *.libs and *.dist-info (and no .pth
files). Its sys.executable is that environment's python, so the ``python -m uw_stereo_addon``
subprocess the operator starts sees no cv2 either, as in Blender, whose own Python ships numpy and
nothing else the extension needs. (``python -S`` with a PYTHONPATH would hide them from the child
only: the operator's subprocess runs without -S, and site would put the hidden packages back.)

The pinned wheels are downloaded once into wheels_cache/ (git-ignored); without a network the
download fails and so does this test (never skipped)."""

import json
import os
import site
import subprocess
import sys
import textwrap
import zipfile
from fnmatch import fnmatchcase
from pathlib import Path

import pytest
from conftest import REPO

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
WHEELS_CACHE = REPO / "wheels_cache"  # build_extension.py's default cache; git-ignored
BUNDLED = ("cv2", "scipy", "pycolmap")
# site-packages entries the child must not see: the packages, their vendored libraries, metadata
# (and .pth files, which could add paths back)
HIDDEN = ("cv2", "opencv*", "scipy", "scipy[-.]*", "pycolmap", "pycolmap[-.]*", "*.pth")
MARKER = "SHIPPED-EXTENSION-OK"

CHILD = textwrap.dedent(r'''
    import csv, importlib, json, os, subprocess, sys, time
    from pathlib import Path

    cfg = json.loads(sys.argv[1])
    sample, user = Path(cfg["sample"]), Path(cfg["user"])
    BUNDLED = cfg["bundled"]

    def probe(pythonpath):
        """Import the bundled packages in a fresh `sys.executable` process, as the operators' CLI
        subprocess runs (PYTHONPATH = this process's sys.path); returns (returncode, output)."""
        code = "import " + ", ".join(BUNDLED) + "; print(*[m.__file__ for m in (" + ", ".join(BUNDLED) + ")])"
        r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=os.pathsep.join(pythonpath)),
                           capture_output=True, text=True)
        return r.returncode, (r.stdout + r.stderr).strip()

    # 1. the hiding works, here and in a subprocess like the CLI's, before anything is installed
    for name in BUNDLED:
        try:
            importlib.import_module(name)
        except ImportError:
            continue
        raise SystemExit(f"{name} imports before the extension is installed: the venv's copy is not hidden")
    code, out = probe(sys.path)
    assert code != 0, f"a subprocess with this sys.path still imports the bundled packages: {out}"
    import numpy  # what Blender itself ships must still be there

    # 2. install the zip offline into a fresh user folder, the way a user installs from a file
    os.environ["BLENDER_USER_RESOURCES"] = str(user)
    import bpy, addon_utils
    t0 = time.monotonic()
    bpy.context.preferences.extensions.repos.new(name="local", module="local",
                                                 custom_directory=cfg["repo"], source='USER')
    bpy.ops.extensions.package_install_files(filepath=cfg["zip"], repo="local", enable_on_install=True,
                                             overwrite=True)
    package = "bl_ext.local.uw_stereo"
    assert addon_utils.check(package)[1], "the installed extension is not enabled"
    print(f"installed and enabled in {time.monotonic() - t0:.1f} s", flush=True)
    local = str(user) + os.sep
    for name in BUNDLED:
        path = importlib.import_module(name).__file__
        assert path.startswith(local) and "/.local/lib/python3.11/site-packages/" in path, (name, path)
    extension_root = Path(importlib.import_module(package).__file__).parent
    assert str(extension_root).startswith(cfg["repo"]), extension_root
    code, out = probe([str(extension_root), *sys.path])  # exactly the CLI's PYTHONPATH (cli_job.py)
    assert code == 0, f"the operators' CLI subprocess cannot import the bundled wheels: {out}"
    assert all(p.startswith(local) and "/.local/" in p for p in out.split()), out

    # 3. calibrate through the operator (headless: it waits for its CLI subprocess)
    project = json.loads((sample / "project.json").read_text())
    housings, water = project["housings"], project["water"]
    water_index = importlib.import_module(package + ".uw_stereo_addon.geometry.ports").water_index
    s = bpy.context.scene.uw_stereo
    s.air_set, s.water_set = str(sample / project["sets"]["air"]), str(sample / project["sets"]["water"])
    s.target_spec = project["target"]
    s.glass_thickness_mm = (housings["left"]["glass_thickness_mm"], housings["right"]["glass_thickness_mm"])
    s.n_glass = (housings["left"]["n_glass"], housings["right"]["n_glass"])
    s.n_water = water_index(water["temperature_c"], water["salinity_psu"], water["wavelength_nm"])
    s.calibration_dir = cfg["calibration"]
    t0 = time.monotonic()
    assert bpy.ops.uw_stereo.calibrate() == {'FINISHED'}
    print(f"calibrated in {time.monotonic() - t0:.1f} s", flush=True)
    assert (Path(cfg["calibration"]) / "rig.json").is_file()
    assert s.rig_text in bpy.data.texts, "the calibration did not store its rig in the scene"

    # 4. measure the first bar pair's two clicked ends; the truth comes from the renders
    with open(sample / project["clicks"], newline="") as f:
        clicks = [r for r in csv.DictReader(f) if r["set"] == "bar" and r["kind"] == "length"]
    first = clicks[0]["measurement"]
    ends = [r for r in clicks if r["measurement"] == first]
    assert len(ends) == 2, ends
    truth_mm = json.loads((sample / project["truth"]).read_text())["measurements"][first]["value_mm"]
    pair = ends[0]["pair"]
    left_image, right_image = sample / "bar" / "left" / pair, sample / "bar" / "right" / pair
    # the clicks are a person's (~0.4 px off; 2.5 % on this bar as they are): 'corner' asks for them to be
    # moved onto the bar's checker targets, as the main job does (project.clicks.refine_clicks), with the
    # product's saddle-point refinement (cv2 from the bundled wheel)
    assert [r["refine"] for r in ends] == ["corner", "corner"], ends
    refine_saddle = importlib.import_module(package + ".uw_stereo_addon.measurement.clicks").refine_saddle
    load_grey = importlib.import_module(package + ".uw_stereo_addon.imaging.imagesets").load_grey
    images = {"left": load_grey(str(left_image)), "right": load_grey(str(right_image))}
    points = [[refine_saddle(images[side], (float(r["x_" + side]), float(r["y_" + side]))) for side in images]
              for r in ends]  # [[left (2,), right (2,)] per end]
    bpy.ops.uw_stereo.measure_length(
        left_image=str(left_image), right_image=str(right_image),
        points="; ".join(" ".join(f"{v:.4f}" for p in q for v in p) for q in points),
        point_sigmas=" ".join(str(project["pixel_sigma_px"][r["refine"]]) for r in ends), label=first)
    item = s.measurements[len(s.measurements) - 1]
    assert item.label == first, item.label
    error_pct = abs(item.value_mm - truth_mm) / truth_mm * 100
    print(f"{first}: {item.value_mm:.2f} +- {item.sigma_mm:.2f} mm, truth {truth_mm:.1f} mm "
          f"({error_pct:.3f} %)", flush=True)
    assert error_pct < 1.0, f"{first}: {item.value_mm:.2f} mm, truth {truth_mm} mm"
    print(f"{cfg['marker']} {item.value_mm:.3f}", flush=True)
''')


def build_zip_with_wheels(dist: Path) -> Path:
    """The linux-x64 zip with the pinned wheels; the wheels are downloaded once into WHEELS_CACHE."""
    build = subprocess.run([sys.executable, str(REPO / "scripts" / "build_extension.py"), "--platforms", "linux-x64",
                            "--output-dir", str(dist), "--cache-dir", str(WHEELS_CACHE)],
                           check=False, capture_output=True, text=True)
    if build.returncode != 0:
        pytest.fail("building the linux-x64 zip WITH wheels failed; it downloads the pinned wheels from PyPI into "
                    f"{WHEELS_CACHE} (is the network reachable?):\n{build.stdout[-3000:]}{build.stderr[-3000:]}")
    (zip_path,) = dist.glob("uw_stereo-*-linux_x64.zip")
    with zipfile.ZipFile(zip_path) as archive:
        wheels = [n for n in archive.namelist() if n.endswith(".whl")]
    for name in ("opencv_python_headless", "scipy", "pycolmap"):
        assert any(Path(w).name.startswith(name + "-") for w in wheels), (name, wheels)
    return zip_path


def stripped_python(root: Path) -> tuple[Path, list[str]]:
    """A virtual environment over this interpreter's base Python whose site-packages links to this
    environment's entries except HIDDEN; returns (its python, the names left out)."""
    base = Path(getattr(sys, "_base_executable", sys.executable)).resolve()
    (root / "bin").mkdir(parents=True)
    python = root / "bin" / "python"
    python.symlink_to(base)
    (root / "pyvenv.cfg").write_text(f"home = {base.parent}\ninclude-system-site-packages = false\n"
                                     f"version = {sys.version.split()[0]}\n")
    target = root / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    target.mkdir(parents=True)
    left_out = []
    for folder in map(Path, site.getsitepackages()):
        for entry in sorted(folder.iterdir()) if folder.is_dir() else ():
            if any(fnmatchcase(entry.name.lower(), pattern) for pattern in HIDDEN):
                left_out.append(entry.name)
            elif not (target / entry.name).exists():
                (target / entry.name).symlink_to(entry, target_is_directory=entry.is_dir())
    assert (target / "bpy").exists() and (target / "numpy").exists(), sorted(p.name for p in target.iterdir())
    return python, left_out


@pytest.mark.slow
def test_shipped_zip_with_wheels_calibrates_and_measures_without_the_venvs_packages(tmp_path):
    zip_path = build_zip_with_wheels(tmp_path / "dist")
    python, left_out = stripped_python(tmp_path / "venv")
    for name in BUNDLED:  # the hiding removes something real
        assert name in left_out, (name, left_out)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "BLENDER_", "UW_STEREO_"))}
    env.update(PYTHONUNBUFFERED="1", PYTHONNOUSERSITE="1")
    cfg = {"sample": str(SAMPLE), "user": str(tmp_path / "user"), "repo": str(tmp_path / "repo"), "zip": str(zip_path),
           "calibration": str(tmp_path / "calibration"), "bundled": list(BUNDLED), "marker": MARKER}
    try:
        out = subprocess.run([str(python), "-c", CHILD, json.dumps(cfg)], cwd=tmp_path, env=env, check=False,
                             capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired as e:
        tails = [(t.decode(errors="replace") if isinstance(t, bytes) else t or "")[-3000:]
                 for t in (e.stdout, e.stderr)]
        pytest.fail("the shipped-extension process ran over 600 s:\n" + "\n".join(tails))
    print(out.stdout[-2000:])
    assert out.returncode == 0 and MARKER in out.stdout, (
        f"exit status {out.returncode}\n--- stdout (tail)\n{out.stdout[-4000:]}\n"
        f"--- stderr (tail)\n{out.stderr[-4000:]}")
