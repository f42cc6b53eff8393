"""Import of a stereo image set into the scene: pairing (by name in left/ right/, by name patterns,
by index, by EXIF time, or frame pairs of two videos), a report of what was left out, the pairs
stored in the .blend (scene.uw_stereo.pairs) and the images as image datablocks that refer to the
files (pixels packed into the .blend only when asked)."""

from pathlib import Path

import bpy

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.imaging.imagesets import open_stereo_set
from ..uw_stereo_addon.imaging.pairing import pair_by_index, pair_by_time
from ..uw_stereo_addon.imaging.video import extract_pairs, flash_offset
from .errors import reports_errors


def _load_image(path: Path, pack: bool):
    image = bpy.data.images.load(str(path), check_existing=True)
    if pack and image.packed_file is None:
        image.pack()
    return image


def pair_images(s) -> tuple[object, list[str], str]:
    """(StereoSet, the images left unpaired, a note) for the scene settings ``s``; raises
    UWStereoError with the reason."""
    mode = s.import_mode
    if mode in ('FOLDERS', 'PATTERN'):
        folder = bpy.path.abspath(s.import_folder)
        if not s.import_folder:
            raise UWStereoError("choose the folder to import")
        return open_stereo_set(folder, s.import_pattern if mode == 'PATTERN' else None), [], ""
    left, right = bpy.path.abspath(s.import_left), bpy.path.abspath(s.import_right)
    if not (s.import_left and s.import_right):
        raise UWStereoError("choose the left and the right " + ("video" if mode == 'VIDEO' else "folder"))
    if mode == 'INDEX':
        return pair_by_index(left, right), [], ""
    if mode == 'TIME':
        stereo_set, unpaired = pair_by_time(left, right, tolerance_s=s.import_tolerance_s)
        return stereo_set, unpaired, ""
    if s.video_out.startswith("//") and not bpy.data.filepath:
        raise UWStereoError("save the .blend first (the frames folder is relative to it) or give an absolute folder")
    out = Path(bpy.path.abspath(s.video_out))
    offset = flash_offset(left, right) if s.video_find_offset else s.video_offset
    extract_pairs(left, right, out, offset=offset, step=s.video_step, overwrite=False)
    return open_stereo_set(out), [], f"frame offset {offset:+d}" + (" (from a flash)" if s.video_find_offset else "")


class UWSTEREO_OT_import_set(bpy.types.Operator):
    """Pair a stereo image set and load it into the scene (images refer to the files)"""

    bl_idname = "uw_stereo.import_set"
    bl_label = "Import Stereo Set"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        stereo_set, unpaired, note = pair_images(s)
        try:  # every image first: an unreadable one leaves the previous import as it was
            for left, right in zip(stereo_set.left_paths, stereo_set.right_paths):
                _load_image(left, s.import_pack)
                _load_image(right, s.import_pack)
        except RuntimeError as e:
            self.report({'ERROR'}, f"Blender cannot load an image of the set: {str(e).strip()}")
            return {'CANCELLED'}
        s.pairs.clear()
        for name, left, right in zip(stereo_set.names, stereo_set.left_paths, stereo_set.right_paths):
            pair = s.pairs.add()
            pair.name, pair.left, pair.right = name, str(left), str(right)
        w, h = stereo_set.image_size
        parts = [f"{len(stereo_set)} pairs, {w}x{h} px"] + ([note] if note else [])
        if unpaired:
            parts.append(f"{len(unpaired)} image(s) unpaired")
            for item in unpaired[:10]:
                self.report({'WARNING'}, f"unpaired: {item}")
        s.import_report = "; ".join(parts)
        self.report({'INFO'}, f"Imported {s.import_report}")
        return {'FINISHED'}


classes = (UWSTEREO_OT_import_set,)
