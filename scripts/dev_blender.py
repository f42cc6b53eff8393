"""Use the extension from this checkout in the bpy module, headless, without installing it: a
temporary local extension repository holds a link named ``uw_stereo`` to the checkout. Used by the
Blender tests, the Blender scripts and the Blender benchmarks.

    from dev_blender import enable_extension
    package = enable_extension()          # "bl_ext.uwdev.uw_stereo"; bpy is imported by then

One copy of the core per Blender process: code that runs beside the extension takes the core that
ships inside it (``bl_ext.<repository>.uw_stereo.uw_stereo_addon``), never a second top-level
``uw_stereo_addon``, so its classes are the operators' own (``StereoRig.equals``, ``except
UWStereoError``):

    core = dev_blender.core()                       # the extension's uw_stereo_addon
    read_ply = dev_blender.core("io.ply").read_ply  # one of its modules
    names = dev_blender.operators("names")          # one of the extension's operators modules
"""

import importlib
import importlib.machinery
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CORE = "uw_stereo_addon"  # the core's folder inside the extension
WORKER_CORE_ENV = "UW_STEREO_WORKER_CORE"  # "<package><os.pathsep><extension folder>", for spawned workers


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


def extension_package() -> str:
    """The package of the enabled extension, whichever repository holds it (e.g.
    "bl_ext.user_default.uw_stereo"): the module of the scene settings it registered."""
    bpy = import_bpy()
    settings = getattr(bpy.context.scene, "uw_stereo", None)
    if settings is None:
        raise RuntimeError("the UW Stereo extension is not enabled in this Blender")
    return type(settings).__module__.rpartition(".operators.")[0]


def _module(package: str | None, name: str):
    return importlib.import_module(f"{package or extension_package()}.{name}")


def core(module: str = "", package: str | None = None):
    """The core package that ships inside the extension ``package`` (default: the enabled one), or
    its ``module`` (e.g. "io.ply")."""
    return _module(package, f"{CORE}.{module}" if module else CORE)


def operators(module: str = "", package: str | None = None):
    """The extension's ``operators`` package (default: the enabled extension's), or its ``module``."""
    return _module(package, f"operators.{module}" if module else "operators")


def share_core_with_workers(package: str | None = None) -> None:
    """Let the worker processes this process spawns import the extension's core by its name.

    The core's process pools (the target detection) are spawned: each worker unpickles the functions
    it runs by module name, ``bl_ext.<repository>.uw_stereo.uw_stereo_addon...``, which only
    Blender's extension system defines. A spawned worker runs the parent's main script first (as
    ``__mp_main__``); a script that calls this must call :func:`import_shared_core` there."""
    package = package or extension_package()
    folder = Path(importlib.import_module(package).__file__).parent
    os.environ[WORKER_CORE_ENV] = f"{package}{os.pathsep}{folder}"


def import_shared_core() -> None:
    """In a worker spawned by a process that called :func:`share_core_with_workers` (call it where
    ``__name__ == "__mp_main__"``): the extension's package as a bare package of its folder, so
    ``<package>.uw_stereo_addon`` and its modules import as in the parent. The extension's own
    ``__init__`` (the bpy layer) is not run; the worker never imports bpy."""
    package, _, folder = os.environ.get(WORKER_CORE_ENV, "").partition(os.pathsep)
    if not package:
        return
    parts = package.split(".")
    for k in range(1, len(parts) + 1):
        name = ".".join(parts[:k])
        if name not in sys.modules:
            spec = importlib.machinery.ModuleSpec(name, None, is_package=True)
            spec.submodule_search_locations = [folder] if k == len(parts) else []
            sys.modules[name] = importlib.util.module_from_spec(spec)
