"""The calibration operator: runs ``python -m uw_stereo_addon calibrate`` through
:class:`cli_job.CliJobOperator` (progress in the header, Esc cancels) and on success stores the
calibrated rig and the report in the .blend."""

from pathlib import Path

import bpy

from ..uw_stereo_addon import StereoRig, UWStereoError
from .cli_job import CliJobOperator
from .errors import reports_errors
from .names import CALIBRATION_TEXT
from .rig_store import store_rig, stored_rig_text
from .texts import write_text


def calibrate_command(s) -> list[str]:
    """The CLI arguments for the scene settings ``s`` (scene.uw_stereo)."""
    args = ["calibrate", "--air", bpy.path.abspath(s.air_set), "--water", bpy.path.abspath(s.water_set),
            "--target", s.target_spec, "--glass-thickness-mm", *(f"{v:g}" for v in s.glass_thickness_mm),
            "--n-glass", *(f"{v:g}" for v in s.n_glass), "--n-water", f"{s.n_water:.6g}",
            "--out", bpy.path.abspath(s.calibration_dir)]
    if s.port_type == 'DOME':
        args += ["--dome-radius-mm", *(f"{v:g}" for v in s.dome_radius_mm)]
    elif s.port_type == 'SHARED':
        args.append("--shared-interface")
    return args + (["--estimate-water"] if s.estimate_water else []) + (["--air-housings"] if s.air_housings else [])


class UWSTEREO_OT_calibrate(CliJobOperator, bpy.types.Operator):
    """Calibrate the rig in air and underwater from two stereo sets (Esc cancels). Undo restores the scene's rig and report; the calibration files written (rig.json, report, pictures) stay on disk, replaced ones are not restored"""

    bl_idname = "uw_stereo.calibrate"
    bl_label = "Calibrate"
    job_label = "calibration"

    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False,
                                      description="Replace the outputs and the scene's rig")

    @classmethod
    def poll(cls, context):
        s = context.scene.uw_stereo
        return bool(s.air_set and s.water_set) and not cls.job_running()

    def command(self, context):
        if stored_rig_text(context.scene) is not None and not self.overwrite:
            self.report({'ERROR'}, "This scene already holds a rig; enable 'Overwrite' to replace it")
            return None
        return calibrate_command(context.scene.uw_stereo) + (["--overwrite"] if self.overwrite else [])

    @reports_errors(also=(OSError,), prefix="the calibration ran but its outputs cannot be read: ")
    def done(self, context, lines):
        out = Path(bpy.path.abspath(context.scene.uw_stereo.calibration_dir))
        rig = StereoRig.load_json(out / "rig.json")
        text = (out / "report.md").read_text(encoding="utf-8")
        store_rig(context.scene, rig)
        report = write_text(CALIBRATION_TEXT, text)
        self.report({'INFO'}, f"Calibrated; rig stored in the scene, report in text '{report.name}'")
        return {'FINISHED'}


class UWSTEREO_OT_open_report(bpy.types.Operator):
    """Open the calibration's report.html (tables, warnings and pictures in one file) in the web browser; changes no scene data (nothing to undo)"""

    bl_idname = "uw_stereo.open_report"
    bl_label = "Open Report"

    @reports_errors
    def execute(self, context):
        import webbrowser

        path = Path(bpy.path.abspath(context.scene.uw_stereo.calibration_dir)) / "report.html"
        if not path.is_file():
            raise UWStereoError(f"{path}: no report there yet; calibrate first (or set the Output folder to a "
                                f"calibration's folder)")
        if not webbrowser.open(path.resolve().as_uri()):
            self.report({'WARNING'}, f"no web browser found here; open {path} yourself")
            return {'CANCELLED'}
        self.report({'INFO'}, f"opened {path}")
        return {'FINISHED'}


classes = (UWSTEREO_OT_calibrate, UWSTEREO_OT_open_report)
