"""Blender tests: the real bpy module, headless, with the extension enabled from a local repository
that links to this checkout (scripts/dev_blender.py); the user's Blender configuration is never
read or written."""

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))
pytest.importorskip("bpy")

import dev_blender  # noqa: E402

bpy = dev_blender.import_bpy()
import addon_utils  # noqa: E402  (ships with bpy)

REPO_MODULE = "uwtest"
ADDON = f"bl_ext.{REPO_MODULE}.uw_stereo"


@pytest.fixture(scope="session")
def extension_repo():
    repo, package = dev_blender.add_checkout_repository(REPO_MODULE)
    assert package == ADDON
    yield repo
    bpy.context.preferences.extensions.repos.remove(repo)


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
