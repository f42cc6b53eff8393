"""Blender tests: the real bpy module, headless, with the extension enabled from a local repository
that links to this checkout (scripts/dev_blender.py); the user's Blender configuration is never
read or written.

One copy of the core per process: the tests take the core that ships inside the extension,
``core()`` / ``core("io.ply")`` (bl_ext.uwtest.uw_stereo.uw_stereo_addon...), and its operators
modules, ``extension("names")``, never a second top-level ``uw_stereo_addon``, so their classes are
the operators' own. The command line (``python -m uw_stereo_addon``) runs in its own processes."""

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))
import dev_blender

try:  # never skipped: CI must fail, not pass quietly, when Blender (the bpy module) is missing
    import bpy as _bpy  # noqa: F401
except ImportError as e:
    raise ImportError(f"tests/blender need the bpy module ({e}); bash scripts/setup.sh installs it") from None

bpy = dev_blender.import_bpy()
import addon_utils  # ships with bpy

REPO_MODULE = "uwtest"
ADDON = f"bl_ext.{REPO_MODULE}.uw_stereo"
_repository = []  # the session's extension repository, once added


def repository():
    """The local extension repository linking to this checkout (added on first use)."""
    if not _repository:
        repo, package = dev_blender.add_checkout_repository(REPO_MODULE)
        assert package == ADDON
        _repository.append(repo)
    return _repository[0]


def core(module: str = ""):
    """The core that ships inside the extension, or its ``module`` (e.g. "io.ply")."""
    repository()
    return dev_blender.core(module, ADDON)


def extension(module: str = ""):
    """The extension's operators package, or its ``module`` (e.g. "names", "rig_reader")."""
    repository()
    return dev_blender.operators(module, ADDON)


@pytest.fixture(scope="session")
def extension_repo():
    yield repository()
    bpy.context.preferences.extensions.repos.remove(_repository.pop())


@pytest.fixture
def addon(extension_repo):
    """The extension enabled in an empty file; disabled again afterwards."""
    bpy.ops.wm.read_homefile(use_empty=True)
    module = addon_utils.enable(ADDON, default_set=True, handle_error=dev_blender.raise_error)
    assert module is not None and addon_utils.check(ADDON) == (True, True)
    yield module
    assert addon_utils.check(ADDON)[1], "the extension was disabled during the test"
    addon_utils.disable(ADDON, default_set=True, handle_error=dev_blender.raise_error)
    bpy.ops.wm.read_homefile(use_empty=True)
