"""The correction operator: rectified images of the scene's rig for a set or one pair, through
``python -m uw_stereo_addon correct`` (:class:`cli_job.CliJobOperator`: progress, Esc cancels).
On success the side-by-side preview with epipolar lines is loaded as the image
"UW Stereo Rectified Preview" (shown in any open Image Editor) and the rectification (rig, virtual
views, exact maps back to the original pixels) is kept in the text "UW Stereo Rectification.json"."""

import json
from pathlib import Path

import bpy

from .cli_job import CliJobOperator
from .errors import reports_errors
from .names import PREVIEW_IMAGE, RECTIFICATION_TEXT
from .texts import write_text


def images_folder(s) -> str:
    return bpy.path.abspath(s.correct_set or s.water_set)


class UWSTEREO_OT_correct(CliJobOperator, bpy.types.Operator):
    """Write corrected and rectified images of the underwater set (or one pair) with the scene's rig (Esc cancels). Undo restores the scene (rectification text, preview image); the images and files written stay on disk"""

    bl_idname = "uw_stereo.correct"
    bl_label = "Correct and Rectify"
    job_label = "correction"

    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False, description="Replace existing outputs")

    @classmethod
    def poll(cls, context):
        s = context.scene.uw_stereo
        return bool(s.correct_set or s.water_set) and s.rig_text in bpy.data.texts and not cls.job_running()

    def command(self, context):
        s = context.scene.uw_stereo
        rig = self.scene_rig(context, s.correct_near, s.correct_far, s.corrected_dir)
        rig_file = self.private_rig_file(rig)
        folder = Path(images_folder(s))
        if s.correct_pair:
            images = ["--left", str(folder / "left" / s.correct_pair), "--right", str(folder / "right" / s.correct_pair)]
        else:
            images = ["--set", str(folder)]
        return ["correct", "--rig", rig_file, *images, "--range", f"{s.correct_near:g}", f"{s.correct_far:g}",
                "--centre", s.correct_centre, "--alpha", f"{s.correct_alpha:g}",
                "--out", bpy.path.abspath(s.corrected_dir)] + (["--overwrite"] if self.overwrite else [])

    @reports_errors(also=(OSError, json.JSONDecodeError), prefix="the correction ran but its outputs cannot be read: ")
    def done(self, context, lines):
        out = Path(bpy.path.abspath(context.scene.uw_stereo.corrected_dir))
        rectification = json.loads((out / "rectification.json").read_text(encoding="utf-8"))
        summary = json.loads((out / "correction.json").read_text(encoding="utf-8"))
        write_text(RECTIFICATION_TEXT, json.dumps(rectification, indent=1) + "\n")
        image = bpy.data.images.get(PREVIEW_IMAGE)
        if image is None:
            image = bpy.data.images.load(str(out / "preview.png"))
            image.name = PREVIEW_IMAGE
        else:
            image.filepath = str(out / "preview.png")
            image.reload()
        for window in context.window_manager.windows:
            for area in window.screen.areas:
                if area.type == 'IMAGE_EDITOR':
                    area.spaces.active.image = image
        worst = max(r["max_px"] for r in summary["residual_px"].values())
        self.report({'INFO'}, f"Rectified {len(summary['pairs_written'])} pair(s) into {out}; residual over the "
                              f"range up to {worst:.2f} px; preview in image '{PREVIEW_IMAGE}'")
        return {'FINISHED'}


classes = (UWSTEREO_OT_correct,)
