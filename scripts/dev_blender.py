"""Use the extension from this checkout in the bpy module, headless, without installing it: a
temporary local extension repository holds a link named ``uw_stereo`` to the checkout. Used by the
Blender tests and the Blender benchmarks.

    from dev_blender import enable_extension
    package = enable_extension()          # "bl_ext.uwdev.uw_stereo"; bpy is imported by then
"""

import os
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def import_bpy():
    """Import bpy with an isolated user configuration (never the user's ~/.config/blender)."""
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="uwstereo-blender-user-"))
    import bpy

    return bpy


def add_checkout_repository(repo_module: str = "uwdev"):
    """A local extension repository whose only package, uw_stereo, is this checkout; returns
    (repository, package name "bl_ext.<repo_module>.uw_stereo")."""
    bpy = import_bpy()
    root = Path(tempfile.mkdtemp(prefix="uwstereo-extensions-"))
    (root / "uw_stereo").symlink_to(REPO, target_is_directory=True)
    repo = bpy.context.preferences.extensions.repos.new(name="uw-stereo checkout", module=repo_module,
                                                        custom_directory=str(root), source='USER')
    return repo, f"bl_ext.{repo_module}.uw_stereo"


def raise_error(exc):
    """handle_error for addon_utils.enable/disable: let the error surface."""
    raise exc


def enable_extension(repo_module: str = "uwdev") -> str:
    """Enable the extension from this checkout; returns its package name."""
    _, package = add_checkout_repository(repo_module)
    import addon_utils

    addon_utils.enable(package, default_set=True, handle_error=raise_error)
    return package
