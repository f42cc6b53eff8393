"""The calibration operator: runs ``python -m uw_stereo_addon calibrate`` in a subprocess (Blender's
own Python, sys.executable, with this process's sys.path so it sees the bundled wheels; the
work takes seconds to minutes; Blender must stay responsive), shows its output lines as progress,
cancels with Esc, and on success stores the calibrated rig in the scene. Headless
(bpy.app.background) it waits for the subprocess and prints its output."""

import os
import queue
import subprocess
import sys
import threading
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
    _queue = None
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
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PACKAGE_ROOT), *sys.path]), PYTHONUNBUFFERED="1")
        process = subprocess.Popen(cmd, cwd=str(PACKAGE_ROOT), env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, bufsize=1)
        if bpy.app.background:
            output, _ = process.communicate()
            print(output, end="", flush=True)
            return self._finish(context, process.returncode, output.splitlines())
        # a thread reads the pipe (whole lines, on every platform); the timer empties the queue
        self._queue, self._lines = queue.Queue(), []
        threading.Thread(target=_read_lines, args=(process.stdout, self._queue), daemon=True).start()
        UWSTEREO_OT_calibrate._process = process
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        process = UWSTEREO_OT_calibrate._process
        if event.type == 'ESC':
            self._stop(context)
            self.report({'WARNING'}, "Calibration cancelled; nothing was stored")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        finished = False
        while not self._queue.empty():
            line = self._queue.get()
            if line is None:  # end of the output
                finished = True
                break
            self._lines.append(line)
            if context.area:
                context.area.header_text_set(f"UW Stereo calibration: {line[:120]} (Esc to cancel)")
        if not finished:
            return {'RUNNING_MODAL'}
        returncode = process.wait()
        self._stop(context)
        return self._finish(context, returncode, self._lines)

    def _stop(self, context):
        """End the subprocess if it still runs (terminate, then kill), remove the timer."""
        process = UWSTEREO_OT_calibrate._process
        UWSTEREO_OT_calibrate._process = None
        if process is not None and process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=2)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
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
            text = (out / "report.md").read_text(encoding="utf-8")
        except (UWStereoError, OSError) as e:
            self.report({'ERROR'}, f"the calibration ran but its outputs cannot be read: {e}")
            return {'CANCELLED'}
        store_rig(context.scene, rig)
        report = bpy.data.texts.get("UW Stereo Calibration.md") or bpy.data.texts.new("UW Stereo Calibration.md")
        report.from_string(text)
        for line in lines:
            if line.startswith("warning:"):
                self.report({'WARNING'}, line)
        self.report({'INFO'}, f"Calibrated; rig stored in the scene, report in text '{report.name}'")
        return {'FINISHED'}

    def cancel(self, context):
        if UWSTEREO_OT_calibrate._process is not None:
            self._stop(context)


def _read_lines(stream, lines: queue.Queue) -> None:
    """Put every line of ``stream`` on ``lines``, then None (runs in a thread; touches no bpy)."""
    for line in stream:
        lines.put(line.rstrip("\n"))
    stream.close()
    lines.put(None)


classes = (UWSTEREO_OT_calibrate,)
