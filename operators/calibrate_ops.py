"""The calibration operator: runs ``python -m uw_stereo_addon calibrate`` in a subprocess (Blender's
own Python, sys.executable, with this process's sys.path so it sees the bundled wheels; the
work takes seconds to minutes; Blender must stay responsive), shows its output lines as progress,
cancels with Esc, and on success stores the calibrated rig in the scene. Headless
(bpy.app.background) it waits for the subprocess and prints its output."""

import os
import subprocess
import sys
from pathlib import Path

import bpy

from ..uw_stereo_addon import StereoRig, UWStereoError
from .rig_store import store_rig, stored_rig_text

PACKAGE_ROOT = Path(__file__).resolve().parents[1]  # holds uw_stereo_addon/


def calibrate_command(s) -> list[str]:
    """The CLI call for the scene settings ``s`` (scene.uw_stereo)."""
    out = bpy.path.abspath(s.calibration_dir)
    cmd = [sys.executable, "-m", "uw_stereo_addon", "calibrate", "--air", bpy.path.abspath(s.air_set),
           "--water", bpy.path.abspath(s.water_set), "--target", s.target_spec,
           "--glass-thickness-mm", *(f"{v:g}" for v in s.glass_thickness_mm),
           "--n-glass", *(f"{v:g}" for v in s.n_glass), "--n-water", f"{s.n_water:.6g}", "--out", out]
    return cmd + (["--estimate-water"] if s.estimate_water else [])


class UWSTEREO_OT_calibrate(bpy.types.Operator):
    """Calibrate the rig in air and underwater from two stereo sets (Esc cancels)"""

    bl_idname = "uw_stereo.calibrate"
    bl_label = "Calibrate"

    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False,
                                      description="Replace the outputs and the scene's rig")
    _process = None
    _timer = None
    _lines = None

    @classmethod
    def poll(cls, context):
        s = context.scene.uw_stereo
        return bool(s.air_set and s.water_set) and cls._process is None

    def execute(self, context):
        s = context.scene.uw_stereo
        if stored_rig_text(context.scene) is not None and not self.overwrite:
            self.report({'ERROR'}, "This scene already holds a rig; enable 'Overwrite' to replace it")
            return {'CANCELLED'}
        cmd = calibrate_command(s) + (["--overwrite"] if self.overwrite else [])
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PACKAGE_ROOT), *sys.path]))
        process = subprocess.Popen(cmd, cwd=str(PACKAGE_ROOT), env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, bufsize=1)
        if bpy.app.background:
            output, _ = process.communicate()
            print(output, end="", flush=True)
            return self._finish(context, process.returncode, output.splitlines())
        UWSTEREO_OT_calibrate._process = process
        self._lines = []
        os.set_blocking(process.stdout.fileno(), False)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        process = UWSTEREO_OT_calibrate._process
        if event.type == 'ESC':
            process.terminate()
            process.wait()
            self._stop(context)
            self.report({'WARNING'}, "Calibration cancelled; nothing was stored")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        for line in iter(process.stdout.readline, ""):
            self._lines.append(line.rstrip())
            if context.area:
                context.area.header_text_set(f"UW Stereo calibration: {line.strip()[:120]} (Esc to cancel)")
        if process.poll() is None:
            return {'RUNNING_MODAL'}
        self._lines += process.stdout.read().splitlines()
        self._stop(context)
        return self._finish(context, process.returncode, self._lines)

    def _stop(self, context):
        UWSTEREO_OT_calibrate._process = None
        context.window_manager.event_timer_remove(self._timer)
        if context.area:
            context.area.header_text_set(None)

    def _finish(self, context, returncode, lines):
        if returncode != 0:
            errors = [line for line in lines if line.startswith("error:")]
            self.report({'ERROR'}, errors[-1] if errors else f"calibration failed: {lines[-1] if lines else ''}")
            return {'CANCELLED'}
        out = Path(bpy.path.abspath(context.scene.uw_stereo.calibration_dir))
        try:
            rig = StereoRig.load_json(out / "rig.json")
        except UWStereoError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        store_rig(context.scene, rig)
        report = bpy.data.texts.get("UW Stereo Calibration.md") or bpy.data.texts.new("UW Stereo Calibration.md")
        report.from_string((out / "report.md").read_text(encoding="utf-8"))
        for line in lines:
            if line.startswith("warning:"):
                self.report({'WARNING'}, line)
        self.report({'INFO'}, f"Calibrated; rig stored in the scene, report in text '{report.name}'")
        return {'FINISHED'}

    def cancel(self, context):
        if UWSTEREO_OT_calibrate._process is not None:
            UWSTEREO_OT_calibrate._process.terminate()
            self._stop(context)


classes = (UWSTEREO_OT_calibrate,)
