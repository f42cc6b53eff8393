"""The core's folders are layers: a module imports only its own layer and lower ones (docs/architecture.md)."""

import ast
from pathlib import Path

from conftest import REPO

CORE = REPO / "uw_stereo_addon"
#: bottom to top; ``errors`` (the error base classes) is below everything
LAYERS = ["errors", "io", "geometry", "imaging", "rectification", "reconstruction", "calibration", "measurement",
          "planning",
          "project", "survey", "cli"]
#: the package's own entry points, above every layer
TOP = {"__init__", "__main__"}


def layer_of(module: str) -> int:
    """Layer index of a core module given as its dotted path inside uw_stereo_addon."""
    head = module.split(".")[0]
    if head in TOP:
        return len(LAYERS)
    assert head in LAYERS, f"uw_stereo_addon/{head} is in no layer: add it to LAYERS and docs/architecture.md"
    return LAYERS.index(head)


def core_imports(relative, source: str):
    """(line, imported core module as a dotted path inside uw_stereo_addon) of every import in the
    source of the core file at ``relative`` (a path inside uw_stereo_addon)."""
    package = list(relative.with_suffix("").parts)[:-1]
    for node in ast.walk(ast.parse(source, filename=str(relative))):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = package[: len(package) - (node.level - 1)]
            target = base + (node.module.split(".") if node.module else [])
            if not target:  # ``from .. import x`` at the top: a layer, or a name of the public API
                yield from ((node.lineno, a.name if a.name in LAYERS else "__init__") for a in node.names)
            else:
                yield node.lineno, ".".join(target)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            for name in names:
                if name == "uw_stereo_addon" or name.startswith("uw_stereo_addon."):
                    yield node.lineno, name.removeprefix("uw_stereo_addon").lstrip(".") or "__init__"


def violations(files):
    """Every import of a higher layer in ``files`` ((path inside uw_stereo_addon, source) pairs)."""
    found = []
    for relative, source in files:
        module = ".".join(relative.with_suffix("").parts)
        mine = layer_of(module)
        for line, target in core_imports(relative, source):
            if layer_of(target) > mine:
                found.append(f"uw_stereo_addon/{relative}:{line} imports {target}, above its layer "
                             f"{module.split('.')[0]}")
    return found


def core_files():
    return [(p.relative_to(CORE), p.read_text()) for p in sorted(CORE.rglob("*.py"))]


def test_every_module_imports_only_its_layer_and_lower_ones():
    assert not violations(core_files())


def test_every_core_folder_is_a_layer():
    folders = {p.name for p in CORE.iterdir() if p.is_dir() and p.name != "__pycache__"}
    modules = {p.stem for p in CORE.glob("*.py")}
    assert folders <= set(LAYERS), folders - set(LAYERS)
    assert modules <= set(LAYERS) | TOP, modules - set(LAYERS) - TOP


def test_the_check_sees_upward_imports():
    """The rule can fail: a geometry module importing the project layer, relatively or absolutely, and
    a module importing the package's public API (the top) are each reported; a lower import is not."""
    probe = Path("geometry") / "probe.py"
    for source in ("from ..project.config import load_project\n", "import uw_stereo_addon.cli\n",
                   "from .. import load_rig\n", "def f():\n    from ..measurement import measures\n"):
        assert len(violations([(probe, source)])) == 1, source
    assert not violations([(probe, "from ..io.files import atomic_write_text\nfrom .camera import PinholeCamera\n")])
