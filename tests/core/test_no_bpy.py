"""The core never imports Blender modules, and imports in a Python where they do not exist."""

import ast
import subprocess
import sys

from conftest import REPO

BLENDER_MODULES = {"bpy", "mathutils", "gpu", "bmesh", "bpy_extras", "bl_math", "aud", "blf", "idprop"}


def test_no_blender_imports_in_core_source():
    offenders = []
    for path in sorted((REPO / "uw_stereo_addon").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            offenders += [f"{path.relative_to(REPO)}:{node.lineno} {n}" for n in names
                          if n.split(".")[0] in BLENDER_MODULES]
    assert not offenders, offenders


def test_core_imports_with_blender_modules_blocked():
    code = (
        "import sys\n"
        f"for m in {sorted(BLENDER_MODULES)!r}: sys.modules[m] = None\n"
        "import uw_stereo_addon, uw_stereo_addon.__main__, uw_stereo_addon.geometry.fermat, uw_stereo_addon.geometry.refraction_table\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
