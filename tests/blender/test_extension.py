"""The extension in real Blender (bpy module): manifest, install from a zip, registration,
operators headless, the panel's draw(), save/reload, and a clean unregister."""

import ast
import importlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import dev_blender
import numpy as np
import pytest
from conftest import ADDON, REPO, addon_utils, bpy, core, extension

StereoRig = core().StereoRig
refraction = core("geometry.refraction_table")
format_table, refraction_table = refraction.format_table, refraction.refraction_table
names = extension("names")

SAMPLE_RIG = REPO / "sample_projects" / "flat_port_pair" / "rig.json"
OPERATORS = ("load_rig", "export_rig", "refraction_report", "build_rig", "rig_from_scene", "set_water", "add_target",
             "generate_poses", "render_set", "calibrate", "apply_defaults")


def blender_ext_cli():
    """Blender's extension CLI, shipped inside the bpy module (bpy/<version>/scripts/...)."""
    scripts = Path(bpy.__file__).resolve().parents[2]  # .../scripts/modules/bpy/__init__.py
    return scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"


def test_manifest_passes_blender_validate():
    out = subprocess.run([sys.executable, str(blender_ext_cli()), "validate", str(REPO)],
                         check=False, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_zip_installs_and_enables_in_a_fresh_blender(tmp_path):
    """Build the zip with the project's build script, install it the way a user does (from a file,
    into a local repository), enable it, run an operator, uninstall: in a separate Blender process."""
    dist = tmp_path / "dist"
    build = subprocess.run([sys.executable, str(REPO / "scripts" / "build_extension.py"), "--no-wheels",
                            "--output-dir", str(dist)], check=False, capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    (zip_path,) = dist.glob("uw_stereo-*.zip")
    script = textwrap.dedent(f"""
        import os, sys
        os.environ["BLENDER_USER_RESOURCES"] = {str(tmp_path / "user")!r}
        import bpy, addon_utils
        repo = bpy.context.preferences.extensions.repos.new(
            name="local", module="local", custom_directory={str(tmp_path / "repo")!r}, source='USER')
        bpy.ops.extensions.package_install_files(filepath={str(zip_path)!r}, repo="local",
                                                 enable_on_install=True, overwrite=True)
        assert "bl_ext.local.uw_stereo" in {{m.__name__ for m in addon_utils.modules()}}
        assert addon_utils.check("bl_ext.local.uw_stereo")[1], "not enabled"
        assert hasattr(bpy.types.Scene, "uw_stereo")
        bpy.ops.uw_stereo.load_rig(filepath={str(SAMPLE_RIG)!r})
        assert {names.RIG_TEXT!r} in bpy.data.texts
        addon_utils.disable("bl_ext.local.uw_stereo", default_set=True)
        assert not hasattr(bpy.types.Scene, "uw_stereo")
        print("INSTALLED-OK")
    """)
    out = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True, text=True, cwd=tmp_path)
    assert "INSTALLED-OK" in out.stdout, out.stdout[-3000:] + out.stderr[-3000:]


def extension_classes():
    """Every class the extension registers (its operators' and panels' class lists)."""
    return extension("").classes + importlib.import_module(f"{ADDON}.panels").classes


def registered_operator(idname: str):
    """The RNA type of the operator ``idname`` ("uw_stereo.load_rig"), or None when no such operator
    is registered (``hasattr(bpy.ops.x, name)`` is true for any name, so it cannot tell)."""
    module, name = idname.split(".")
    try:
        return getattr(getattr(bpy.ops, module), name).get_rna_type()
    except KeyError:
        return None


def panel_operator_idnames() -> set[str]:
    """Every operator idname the panels' draw code names as a literal (``layout.operator("...")``)."""
    found = set()
    for path in sorted((REPO / "panels").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "operator"
                    and node.args and isinstance(node.args[0], ast.Constant)):
                found.add(node.args[0].value)
    return found


def test_everything_registers(addon):
    classes = extension_classes()
    operators = [c for c in classes if issubclass(c, bpy.types.Operator)]
    assert len(operators) >= len(OPERATORS) and all(c.is_registered for c in classes)
    for cls in operators:
        rna = registered_operator(cls.bl_idname)
        assert rna is not None and rna.identifier == cls.bl_rna.identifier, cls.bl_idname
    for op in OPERATORS:
        assert registered_operator(f"uw_stereo.{op}") is not None, op
        assert getattr(bpy.ops.uw_stereo, op).poll() in (True, False)
    assert registered_operator("uw_stereo.no_such_operator") is None  # the lookup can fail
    for cls in classes:
        base = next(b for b in (bpy.types.Operator, bpy.types.Panel, bpy.types.PropertyGroup, bpy.types.UIList,
                                bpy.types.AddonPreferences, bpy.types.Menu) if issubclass(cls, b))
        assert base.bl_rna_get_subclass_py(cls.bl_rna.identifier) is cls, cls.__name__
    assert hasattr(bpy.types.Scene, "uw_stereo")
    assert bpy.context.scene.uw_stereo.rig_text == names.RIG_TEXT == "UW Stereo Rig.json"


def test_one_core_per_process(addon):
    """The tests and the scripts (dev_blender.core) use the core inside the extension, the operators' own."""
    import dev_blender

    assert extension("rig_store").StereoRig is StereoRig is dev_blender.core().StereoRig
    assert dev_blender.extension_package() == ADDON and dev_blender.core("io.ply") is core("io.ply")
    assert dev_blender.operators("names") is names


def test_preferences_give_new_files_their_defaults_and_saved_files_keep_theirs(addon, tmp_path):
    prefs = bpy.context.preferences.addons[ADDON].preferences
    before = tuple(prefs.glass_thickness_mm), prefs.pixel_sigma, prefs.correct_far
    prefs.glass_thickness_mm, prefs.pixel_sigma, prefs.correct_far = (12.0, 20.0), 0.5, 2.5
    s = bpy.context.scene.uw_stereo
    s.pixel_sigma = 0.2
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "mine.blend"))
    bpy.ops.wm.read_homefile(use_empty=True)  # a new file
    s = bpy.context.scene.uw_stereo
    assert tuple(s.glass_thickness_mm) == (12.0, 20.0) and s.pixel_sigma == pytest.approx(0.5)
    assert s.correct_far == pytest.approx(2.5) and s.defaults_applied
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "mine.blend"))
    s = bpy.context.scene.uw_stereo
    assert s.pixel_sigma == pytest.approx(0.2)  # never replaced in a saved file
    assert bpy.ops.uw_stereo.apply_defaults() == {'FINISHED'} and s.pixel_sigma == pytest.approx(0.5)
    prefs.glass_thickness_mm, prefs.pixel_sigma, prefs.correct_far = before


def test_every_panel_button_names_a_registered_operator(addon):
    idnames = panel_operator_idnames()
    assert len(idnames) >= 10, idnames  # the scan finds the panels' buttons
    assert not [i for i in idnames if registered_operator(i) is None]


def test_disable_leaves_nothing_behind(extension_repo):
    assert not {name for name in dir(bpy.types) if name.startswith("UWSTEREO")}
    addon_utils.enable(ADDON, default_set=True, handle_error=dev_blender.raise_error)
    classes = extension_classes()
    assert all(c.is_registered for c in classes)
    addon_utils.disable(ADDON, default_set=True, handle_error=dev_blender.raise_error)
    assert len(classes) >= 30 and not [c.__name__ for c in classes if c.is_registered]
    assert not {name for name in dir(bpy.types) if name.startswith("UWSTEREO")}
    assert not hasattr(bpy.types.Scene, "uw_stereo")
    assert not [op for op in OPERATORS if registered_operator(f"uw_stereo.{op}") is not None]


def test_load_rig_stores_it_exactly(addon):
    assert bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG)) == {'FINISHED'}
    text = bpy.data.texts[names.RIG_TEXT]
    assert StereoRig.from_dict(json.loads(text.as_string())).equals(StereoRig.load_json(SAMPLE_RIG))


def test_load_rig_refuses_to_replace_silently(addon):
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    text = bpy.data.texts[names.RIG_TEXT]
    text.from_string(text.as_string() + " ")
    kept = text.as_string()
    with pytest.raises(RuntimeError, match="already holds a rig"):
        bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    assert bpy.data.texts[names.RIG_TEXT].as_string() == kept
    assert bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG), replace_existing=True) == {'FINISHED'}


@pytest.mark.parametrize("content, match", [
    ("{not json", "not valid JSON"),
    (json.dumps({"schema_version": 1}), "left: missing field"),
])
def test_bad_rig_file_is_a_clear_error(addon, tmp_path, content, match):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.uw_stereo.load_rig(filepath=str(path))
    assert names.RIG_TEXT not in bpy.data.texts


def test_refraction_report_equals_core(addon):
    assert not bpy.ops.uw_stereo.refraction_report.poll()
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    settings = bpy.context.scene.uw_stereo
    settings.table_distances = "0.8 2 4"
    settings.reference_distance = 2.0
    assert bpy.ops.uw_stereo.refraction_report() == {'FINISHED'}
    report = bpy.data.texts[names.REFRACTION_TEXT].as_string()
    rig = StereoRig.load_json(SAMPLE_RIG)
    for cam in (rig.left, rig.right):
        assert format_table(refraction_table(cam, [0.8, 2.0, 4.0], reference_m=2.0), reference_m=2.0) in report
    settings.table_distances = "0.8 far"
    with pytest.raises(RuntimeError, match="distances"):
        bpy.ops.uw_stereo.refraction_report()


def test_export_rig(addon, tmp_path):
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    out = tmp_path / "rig.json"
    assert bpy.ops.uw_stereo.export_rig(filepath=str(out), file_format='JSON') == {'FINISHED'}
    assert StereoRig.load_json(out).equals(StereoRig.load_json(SAMPLE_RIG))
    with pytest.raises(RuntimeError, match="already exists"):
        bpy.ops.uw_stereo.export_rig(filepath=str(out), file_format='JSON')
    assert bpy.ops.uw_stereo.export_rig(filepath=str(tmp_path / "rig.yaml"), file_format='YAML') == {'FINISHED'}
    import cv2

    fs = cv2.FileStorage(str(tmp_path / "rig.yaml"), cv2.FILE_STORAGE_READ)
    np.testing.assert_array_equal(fs.getNode("K1").mat(), StereoRig.load_json(SAMPLE_RIG).left.pinhole.K)
    fs.release()


def test_rig_survives_save_and_reload(addon, tmp_path):
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    blend = tmp_path / "session.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.read_homefile(use_empty=True)
    assert names.RIG_TEXT not in bpy.data.texts
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    store = extension("rig_store")
    assert store.load_stored_rig(bpy.context.scene).to_dict() == StereoRig.load_json(SAMPLE_RIG).to_dict()


class _Layout:
    """Records what a panel draws; checks that every prop() names a real property."""

    def __init__(self, log):
        self.log = log

    def _child(self, *args, **kwargs):
        return _Layout(self.log)

    box = column = row = _child

    def label(self, *, text="", icon='NONE'):
        self.log.append(("label", text, icon))

    def operator(self, idname, **kwargs):
        assert registered_operator(idname) is not None, idname
        self.log.append(("operator", idname))

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, name
        self.log.append(("prop", name))

    def template_list(self, list_type, list_id, data, collection, active_data, active_name, **kwargs):
        assert hasattr(bpy.types, list_type), list_type
        assert collection in data.bl_rna.properties and active_name in active_data.bl_rna.properties
        self.log.append(("list", collection))


def _draw(panel_cls):
    log = []
    panel = type("P", (), {"layout": _Layout(log)})()
    panel_cls.draw(panel, bpy.context)
    return log


def test_panel_draws_in_every_state(addon):
    panel = bpy.types.UWSTEREO_PT_rig
    empty = _draw(panel)
    assert ("label", "No rig in this scene", 'INFO') in empty
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    loaded = _draw(panel)
    assert ("label", "Baseline 250.0 mm", 'NONE') in loaded
    assert ("operator", "uw_stereo.refraction_report") in loaded
    bpy.data.texts[names.RIG_TEXT].from_string("{broken")
    broken = _draw(panel)
    assert any(entry[0] == "label" and entry[2] == 'ERROR' for entry in broken)


def test_calibrate_panel_draws_in_every_state(addon, tmp_path):
    panel = bpy.types.UWSTEREO_PT_calibrate
    assert ("label", "Choose an in-air and an underwater stereo set", 'INFO') in _draw(panel)
    assert not bpy.ops.uw_stereo.calibrate.poll()
    s = bpy.context.scene.uw_stereo
    s.air_set, s.water_set = str(tmp_path / "air"), str(tmp_path / "water")
    assert bpy.ops.uw_stereo.calibrate.poll()
    assert ("operator", "uw_stereo.calibrate") in _draw(panel)
    with pytest.raises(RuntimeError, match="air"):  # the sets do not exist: the CLI's clear error
        bpy.ops.uw_stereo.calibrate()


def test_correct_panel_draws_in_every_state(addon, tmp_path):
    panel = bpy.types.UWSTEREO_PT_correct
    assert ("label", "Calibrate or load a rig first", 'INFO') in _draw(panel)
    assert not bpy.ops.uw_stereo.correct.poll()
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    assert ("label", "Choose the underwater images", 'INFO') in _draw(panel)
    s = bpy.context.scene.uw_stereo
    s.correct_set, s.corrected_dir = str(tmp_path / "nowhere"), str(tmp_path / "out")
    assert bpy.ops.uw_stereo.correct.poll()
    assert ("operator", "uw_stereo.correct") in _draw(panel)
    with pytest.raises(RuntimeError, match="nowhere"):  # no such set: the CLI's clear error, nothing written
        bpy.ops.uw_stereo.correct()
    assert not (tmp_path / "out").exists()
