"""Running a ``python -m uw_stereo_addon`` command from an operator without freezing Blender.

:class:`CliJobOperator` is the base of the operators that do long work through the CLI (Blender's
own Python, sys.executable, with this process's sys.path so it sees the bundled wheels): it shows
the command's output lines in the area header as progress, cancels with Esc (the subprocess is
ended), and reports the command's ``error:`` line when it fails, as it reports a UWStereoError
that :meth:`command` or :meth:`done` raises (errors.reports_errors). Headless (bpy.app.background)
it waits for the subprocess and prints its output. Subclasses give :meth:`command` and :meth:`done`.
"""

import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import bpy

from ..uw_stereo_addon import UWStereoError
from .errors import reports_errors
from .rig_store import load_stored_rig

PACKAGE_ROOT = Path(__file__).resolve().parents[1]  # holds uw_stereo_addon/


class CliJobOperator:
    """Mixin for a bpy.types.Operator; one job per operator class runs at a time.

    A finished job is one undo step (OPTYPE_UNDO: Blender pushes it when the modal operator returns
    FINISHED): Ctrl+Z restores the scene as it was before the job; the files the command wrote stay on
    disk (say so in the subclass's docstring, Blender's tooltip). A cancelled or failed job stores
    nothing in the scene and pushes no step."""

    bl_options = {'REGISTER', 'UNDO'}  # noqa: RUF012 (Blender's own class attribute, read at registration)
    job_label = "job"
    _process = None
    _timer = None
    _queue = None
    _lines = None

    def command(self, context) -> list[str] | None:
        """The CLI arguments after ``-m uw_stereo_addon``; None after reporting why not, or raises
        UWStereoError with the reason."""
        raise NotImplementedError

    def done(self, context, lines: list[str]) -> set:
        """Use the outputs of a successful run; returns the operator result."""
        raise NotImplementedError

    def private_rig_file(self, rig) -> str:
        """``rig`` written for the CLI into a private temporary folder, removed when the job ends
        (the user's own files are never handed over or touched)."""
        self._scratch = tempfile.mkdtemp(prefix="uw_stereo_")
        return str(rig.save_json(Path(self._scratch) / "rig.json"))

    def _remove_scratch(self):
        if getattr(self, "_scratch", None):
            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None

    def scene_rig(self, context, near: float, far: float, output: str = ""):
        """The scene's rig for a job over ``near``-``far`` m writing to ``output``; raises
        UWStereoError why not: a reversed range, a '//' output folder in a file never saved, no rig."""
        if not near < far:
            raise UWStereoError(f"Near ({near:g} m) must be less than Far ({far:g} m)")
        if output.startswith("//") and not bpy.data.filepath:
            raise UWStereoError("Save the .blend first (the output folder is relative to it) or give an absolute folder")
        return load_stored_rig(context.scene)

    @classmethod
    def job_running(cls) -> bool:
        return cls._process is not None

    def draw(self, context):
        """The Adjust Last Operation panel: no settings to change there (a change would undo the job and
        run it again in the background); the job runs again from its button."""
        redo_note(self.layout)

    @reports_errors
    def execute(self, context):
        args = self.command(context)
        if args is None:
            return {'CANCELLED'}
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PACKAGE_ROOT), *sys.path]), PYTHONUNBUFFERED="1")
        process = subprocess.Popen([sys.executable, "-m", "uw_stereo_addon", *args], cwd=str(PACKAGE_ROOT), env=env,
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        if bpy.app.background:
            output, _ = process.communicate()
            print(output, end="", flush=True)
            return self._finish(context, process.returncode, output.splitlines())
        # a thread reads the pipe (whole lines, on every platform); the timer empties the queue
        self._queue, self._lines = queue.Queue(), []
        threading.Thread(target=_read_lines, args=(process.stdout, self._queue), daemon=True).start()
        type(self)._process = process
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type == 'ESC':
            self._stop(context)
            self._remove_scratch()
            self.report({'WARNING'}, f"{self.job_label.capitalize()} cancelled; nothing was stored")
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
                context.area.header_text_set(f"UW Stereo {self.job_label}: {line[:120]} (Esc to cancel)")
        if not finished:
            return {'RUNNING_MODAL'}
        returncode = type(self)._process.wait()
        self._stop(context)
        return self._finish(context, returncode, self._lines)

    def cancel(self, context):
        if type(self)._process is not None:
            self._stop(context)
        self._remove_scratch()

    def _stop(self, context):
        """End the subprocess if it still runs (terminate, then kill), remove the timer."""
        process = type(self)._process
        type(self)._process = None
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
        self._remove_scratch()
        if returncode != 0:
            errors = [line for line in lines if line.startswith("error:")]
            self.report({'ERROR'}, errors[-1] if errors else f"{self.job_label} failed: {lines[-1] if lines else ''}")
            return {'CANCELLED'}
        for line in lines:
            if line.startswith("warning:"):
                self.report({'WARNING'}, line)
        return self.done(context, lines)


def redo_note(layout) -> None:
    """What the Adjust Last Operation panel of a long job shows instead of its settings."""
    layout.label(text="Run it again from the sidebar to change its settings", icon='INFO')
    layout.label(text="Undo restores the scene; the files written stay on disk")


def _read_lines(stream, lines: queue.Queue) -> None:
    """Put every line of ``stream`` on ``lines``, then None (runs in a thread; touches no bpy)."""
    for line in stream:
        lines.put(line.rstrip("\n"))
    stream.close()
    lines.put(None)
