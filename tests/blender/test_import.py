"""Import of stereo sets into the scene, headless: every pairing mode, the report, images that
refer to the files (not packed unless asked), the set kept in the .blend, and clear errors."""

import numpy as np
import pytest
from conftest import bpy, core
from test_extension import _draw

write_image = core("rectification.images").write_image


def make_set(folder, names=("0001.png", "0002.png", "0003.png")):
    for side in ("left", "right"):
        (folder / side).mkdir(parents=True)
        for n in names:
            write_image(folder / side / n, np.full((30, 40), 100, np.uint8))
    return folder


def test_import_folders_and_reload(addon, tmp_path):
    s = bpy.context.scene.uw_stereo
    panel = bpy.types.UWSTEREO_PT_import
    assert ("operator", "uw_stereo.import_set") in _draw(panel)
    with pytest.raises(RuntimeError, match="choose the folder"):
        bpy.ops.uw_stereo.import_set()
    s.import_folder = str(make_set(tmp_path / "set"))
    assert bpy.ops.uw_stereo.import_set() == {'FINISHED'}
    assert [p.name for p in s.pairs] == ["0001.png", "0002.png", "0003.png"]
    assert s.import_report == "3 pairs, 40x30 px"
    images = [im for im in bpy.data.images if im.filepath.endswith(".png")]
    assert len(images) == 6 and all(im.packed_file is None for im in images)
    assert ("list", "pairs") in _draw(panel)
    blend = tmp_path / "s.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    assert len(bpy.context.scene.uw_stereo.pairs) == 3


def test_import_by_index_and_errors(addon, tmp_path):
    s = bpy.context.scene.uw_stereo
    make_set(tmp_path / "a", names=("x1.png", "x2.png"))
    s.import_mode = 'INDEX'
    s.import_left, s.import_right = str(tmp_path / "a" / "left"), str(tmp_path / "a" / "right")
    assert bpy.ops.uw_stereo.import_set() == {'FINISHED'} and len(s.pairs) == 2
    write_image(tmp_path / "a" / "right" / "x3.png", np.zeros((30, 40), np.uint8))
    with pytest.raises(RuntimeError, match="pairing by index needs the same number"):
        bpy.ops.uw_stereo.import_set()
    assert len(s.pairs) == 2  # the previous import is kept
    s.import_mode = 'FOLDERS'
    s.import_folder = str(tmp_path / "empty")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RuntimeError, match="no such folder"):
        bpy.ops.uw_stereo.import_set()
    s.import_mode = 'VIDEO'
    s.import_left, s.import_right = str(tmp_path / "l.avi"), str(tmp_path / "r.avi")
    with pytest.raises(RuntimeError, match="save the .blend first"):  # //frames of an unsaved file
        bpy.ops.uw_stereo.import_set()
    s.video_out = str(tmp_path / "frames")
    with pytest.raises(RuntimeError, match="cannot open it as a video"):
        bpy.ops.uw_stereo.import_set()
    s.import_pack = True
    s.import_mode = 'FOLDERS'
    s.import_folder = str(make_set(tmp_path / "packed", names=("p.png",)))
    assert bpy.ops.uw_stereo.import_set() == {'FINISHED'}
    assert all(im.packed_file is not None for im in bpy.data.images if "packed" in im.filepath)
