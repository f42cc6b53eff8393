"""Blender tests: the real bpy module, headless, with the extension enabled from a local repository.

BLENDER_USER_RESOURCES points at a temporary folder before bpy is imported, so the tests never read
or write the user's Blender configuration.
"""

import os
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="uwstereo-blender-user-"))
bpy = pytest.importorskip("bpy")
import addon_utils  # noqa: E402  (ships with bpy)

REPO = Path(__file__).resolve().parents[2]
REPO_MODULE = "uwtest"
ADDON = f"bl_ext.{REPO_MODULE}.uw_stereo"


@pytest.fixture(scope="session")
def extension_repo(tmp_path_factory):
    """A local extension repository whose only package, uw_stereo, is this checkout."""
    root = tmp_path_factory.mktemp("extensions")
    (root / "uw_stereo").symlink_to(REPO, target_is_directory=True)
    repo = bpy.context.preferences.extensions.repos.new(
        name="uw-stereo tests", module=REPO_MODULE, custom_directory=str(root), source='USER')
    yield repo
    bpy.context.preferences.extensions.repos.remove(repo)


def _raise(exc):
    raise exc


@pytest.fixture
def addon(extension_repo):
    """The extension enabled in an empty file; disabled again afterwards."""
    bpy.ops.wm.read_homefile(use_empty=True)
    module = addon_utils.enable(ADDON, default_set=True, handle_error=_raise)
    assert module is not None and addon_utils.check(ADDON) == (True, True)
    yield module
    assert addon_utils.check(ADDON)[1], "the extension was disabled during the test"
    addon_utils.disable(ADDON, default_set=True, handle_error=_raise)
    bpy.ops.wm.read_homefile(use_empty=True)
