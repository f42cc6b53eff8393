"""The sidebar's shape (three top-level panels, the others their sub-panels), which operators are
undo steps (and the tooltips of those that are not), one Text datablock per kind."""

import importlib
import re
from pathlib import Path

import pytest
from conftest import ADDON, REPO, bpy, extension
from test_extension import SAMPLE_RIG, extension_classes, registered_operator

names = extension("names")

#: operators that change no scene data (they write files or open a browser): no undo step, and the
#: tooltip says so (docs/user-guide.md, "What undo does")
NO_UNDO = {"uw_stereo.export_rig", "uw_stereo.export_measurements", "uw_stereo.open_report"}
#: undo steps whose files on disk stay: the tooltip says so
WRITES_FILES = {"uw_stereo.calibrate", "uw_stereo.correct", "uw_stereo.reconstruct", "uw_stereo.reconstruct_set",
                "uw_stereo.render_set", "uw_stereo.survey"}
PARENTS = {"UWSTEREO_PT_images_and_rig", "UWSTEREO_PT_reconstruct_and_measure", "UWSTEREO_PT_simulate_and_plan"}


def sidebar_panels():
    return [c for c in extension_classes() if issubclass(c, bpy.types.Panel)
            and c.bl_space_type == 'VIEW_3D' and c.bl_region_type == 'UI' and c.bl_category == "UW Stereo"]


def operators():
    return [c for c in extension_classes() if issubclass(c, bpy.types.Operator)]


def test_sidebar_has_three_top_level_panels_and_sub_panels(addon):
    panels = sidebar_panels()
    top = [c.bl_idname for c in panels if not getattr(c, "bl_parent_id", "")]
    assert top == ["UWSTEREO_PT_images_and_rig", "UWSTEREO_PT_reconstruct_and_measure",
                   "UWSTEREO_PT_simulate_and_plan"]
    registered = {c.bl_idname for c in panels if c.is_registered}
    children = [c for c in panels if getattr(c, "bl_parent_id", "")]
    assert len(children) >= 8
    for cls in children:
        assert cls.bl_parent_id in registered, (cls.bl_idname, cls.bl_parent_id)
        parent = getattr(bpy.types, cls.bl_parent_id)
        assert parent.bl_space_type == cls.bl_space_type and parent.bl_category == cls.bl_category
    order = [c.bl_idname for c in importlib.import_module(f"{ADDON}.panels").classes
             if issubclass(c, bpy.types.Panel)]
    for cls in children:  # a parent registers before its sub-panels
        assert order.index(cls.bl_parent_id) < order.index(cls.bl_idname), cls.bl_idname
    by_parent = {p: [c.bl_idname for c in children if c.bl_parent_id == p] for p in top}
    assert by_parent["UWSTEREO_PT_images_and_rig"] == ["UWSTEREO_PT_import", "UWSTEREO_PT_rig",
                                                       "UWSTEREO_PT_calibrate"]
    assert by_parent["UWSTEREO_PT_reconstruct_and_measure"] == ["UWSTEREO_PT_correct", "UWSTEREO_PT_reconstruct",
                                                                "UWSTEREO_PT_measure", "UWSTEREO_PT_survey"]
    assert by_parent["UWSTEREO_PT_simulate_and_plan"] == ["UWSTEREO_PT_render", "UWSTEREO_PT_plan"]
    assert bpy.types.UWSTEREO_PT_click.bl_space_type == 'IMAGE_EDITOR'  # the Image Editor's panel stays alone


def test_operators_that_change_the_scene_are_undo_steps(addon):
    ops = {c.bl_idname: c for c in operators()}
    assert NO_UNDO | WRITES_FILES <= set(ops), "a listed operator is gone: update the lists and the user guide"
    for idname, cls in ops.items():
        options = getattr(cls, "bl_options", set())
        description = registered_operator(idname).description.lower()  # Blender's tooltip
        if idname in NO_UNDO:
            assert 'UNDO' not in options, idname
            assert "undo" in description or "no scene data" in description, (idname, description)
        else:
            assert 'UNDO' in options and 'REGISTER' in options, f"{idname}: changes scene data but is no undo step"
        if idname in WRITES_FILES:
            assert "undo" in description and "on disk" in description, (idname, description)


def snapshot():
    """What a file-only operator must leave as it is."""
    data = {kind: sorted(getattr(bpy.data, kind).keys()) for kind in
            ("objects", "meshes", "collections", "images", "materials", "texts", "cameras")}
    data["texts:content"] = {t.name: t.as_string() for t in bpy.data.texts}
    return data


def test_file_only_operators_change_no_scene_data(addon, tmp_path):
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    before = snapshot()
    assert bpy.ops.uw_stereo.export_rig(filepath=str(tmp_path / "rig.json"), file_format='JSON') == {'FINISHED'}
    assert (tmp_path / "rig.json").is_file() and snapshot() == before
    bpy.context.scene.uw_stereo.calibration_dir = str(tmp_path)  # no report.html there
    with pytest.raises(RuntimeError, match="no report there"):
        bpy.ops.uw_stereo.open_report()
    assert snapshot() == before


def test_each_kind_of_text_is_one_datablock_reused(addon):
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))
    settings = bpy.context.scene.uw_stereo
    settings.table_distances, settings.reference_distance = "0.8 2 4", 2.0
    assert bpy.ops.uw_stereo.refraction_report() == {'FINISHED'}
    first = bpy.data.texts[names.REFRACTION_TEXT].as_string()
    settings.table_distances = "1 3"  # a shorter report: the old one must not show through
    assert bpy.ops.uw_stereo.refraction_report() == {'FINISHED'}
    assert bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG), replace_existing=True) == {'FINISHED'}
    texts = sorted(bpy.data.texts.keys())
    assert texts == sorted([names.RIG_TEXT, names.REFRACTION_TEXT]), texts  # no "....001"
    second = bpy.data.texts[names.REFRACTION_TEXT].as_string()
    assert second and first not in second and not second.endswith(first[-200:])  # cleared, then written
    write_text = extension("texts").write_text
    assert write_text(names.SUMMARY_TEXT, "a\nb\n") is write_text(names.SUMMARY_TEXT, "c\n")
    assert bpy.data.texts[names.SUMMARY_TEXT].as_string() == "c\n"
    assert [t.name for t in bpy.data.texts if t.name.startswith(names.SUMMARY_TEXT)] == [names.SUMMARY_TEXT]


def test_no_operator_creates_a_text_itself():
    """Every Text datablock is made through texts.write_text (get or new, cleared): none other calls
    bpy.data.texts.new."""
    offenders = [str(p.relative_to(REPO)) for p in sorted([*REPO.glob("operators/*.py"), *REPO.glob("scripts/*.py")])
                 if "texts.new(" in p.read_text() and p.name != "texts.py"]
    assert not offenders, offenders


# the operator methods that need no error path: the modal loops handle their own ends (Esc, the job's exit)
UNGUARDED = {("UWSTEREO_OT_click_points", "modal"), ("CliJobOperator", "modal")}


def test_every_operator_method_reports_errors(addon):
    """Each execute / invoke of the extension's operators goes through reports_errors: bad input
    and bugs alike end as an ERROR report and a cancelled operator, never a traceback."""
    unguarded = []
    for cls in extension_classes():
        if not issubclass(cls, bpy.types.Operator):
            continue
        for name in ("execute", "invoke", "modal"):
            owner = next((k for k in cls.__mro__ if name in vars(k)), None)
            if owner is None or owner is bpy.types.Operator or (owner.__name__, name) in UNGUARDED:
                continue
            if not hasattr(getattr(owner, name), "__wrapped__"):
                unguarded.append(f"{owner.__name__}.{name}")
    assert not unguarded, unguarded


def test_a_bug_is_an_internal_error_report_with_a_log(addon, monkeypatch):
    measure_ops = extension("measure_ops")
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG))

    def broken(text):
        return 1 / 0

    monkeypatch.setattr(measure_ops, "parse_points", broken)
    with pytest.raises(RuntimeError, match=r"internal error: ZeroDivisionError: .* \(the traceback is in (\S+);") as e:
        bpy.ops.uw_stereo.measure_length(points="1 2 3 4; 5 6 7 8")
    log = re.search(r"the traceback is in (\S+);", str(e.value)).group(1)
    assert "Traceback" in Path(log).read_text() and "ZeroDivisionError" in Path(log).read_text()
    assert len(bpy.context.scene.uw_stereo.measurements) == 0
