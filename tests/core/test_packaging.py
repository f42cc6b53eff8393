"""pyproject.toml (the pip package of the core) agrees with the tree, requirements.txt and the
extension's manifest, so that a new core folder is never left out of `pip install .`."""

import importlib.util
import re
import tomllib
from pathlib import Path

from conftest import REPO

PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
MANIFEST = tomllib.loads((REPO / "blender_manifest.toml").read_text(encoding="utf-8"))


def core_packages_on_disk() -> set[str]:
    """Dotted names of uw_stereo_addon and every folder below it that holds Python files."""
    core = REPO / "uw_stereo_addon"
    folders = {p.parent for p in core.rglob("*.py") if "__pycache__" not in p.parts}
    return {".".join(f.relative_to(REPO).parts) for f in folders}


def test_pyproject_lists_every_core_subpackage():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    on_disk = core_packages_on_disk()
    assert on_disk - listed == set(), "add these to [tool.setuptools] packages in pyproject.toml"
    assert listed - on_disk == set(), "listed in pyproject.toml but not a folder of Python files"
    assert all(name == "uw_stereo_addon" or name.startswith("uw_stereo_addon.") for name in listed)
    for name in listed:
        assert (REPO.joinpath(*name.split(".")) / "__init__.py").is_file(), f"{name} has no __init__.py"


def test_console_command_is_the_cli():
    assert PYPROJECT["project"]["scripts"] == {"uw-stereo": "uw_stereo_addon.cli:main"}
    assert "uw_stereo_addon.cli" in PYPROJECT["tool"]["setuptools"]["packages"]


def test_dependencies_are_the_pins_of_requirements_txt():
    pins = {}
    for line in (REPO / "requirements.txt").read_text(encoding="utf-8").splitlines():
        requirement = line.split("#")[0].strip()
        if requirement:
            name = re.split(r"[<>=!~ ;\[]", requirement, maxsplit=1)[0]
            pins[name.lower()] = requirement.replace(" ", "")
    expected = {name: spec for name, spec in pins.items() if name not in {"bpy", "pytest"}}
    declared = {re.split(r"[<>=!~ ;\[]", d, maxsplit=1)[0].lower(): d.replace(" ", "")
                for d in PYPROJECT["project"]["dependencies"]}
    assert declared == expected


def test_licence_and_version_agree_with_the_manifest():
    assert MANIFEST["license"] == [f"SPDX:{PYPROJECT['project']['license']}"]
    assert PYPROJECT["project"]["license"] == "GPL-3.0-or-later"
    assert PYPROJECT["project"]["version"] == MANIFEST["version"]
    text = (REPO / "LICENSE").read_text(encoding="utf-8")
    assert "GNU GENERAL PUBLIC LICENSE" in text and "Version 3, 29 June 2007" in text


def test_extension_zip_ships_the_licence_but_not_the_pip_files():
    spec = importlib.util.spec_from_file_location("build_extension", REPO / "scripts" / "build_extension.py")
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    patterns = build.ALWAYS_SKIPPED + MANIFEST["build"]["paths_exclude_pattern"]
    assert not build.is_excluded(Path("LICENSE"), False, patterns)
    assert build.is_excluded(Path("pyproject.toml"), False, patterns)
    assert build.is_excluded(Path("uw_stereo.egg-info"), True, patterns)
