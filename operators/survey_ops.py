"""The survey operator: every pair of a survey folder (survey.json) through
``python -m uw_stereo_addon survey`` on a Dask cluster (:class:`cli_job.CliJobOperator`: the pairs
done, the rate and the time left in the header, Esc cancels; a rerun goes on where it stopped).
On success the survey's summary is kept in the text "UW Stereo Survey.md"."""

from pathlib import Path

import bpy

from .cli_job import CliJobOperator, redo_note
from .errors import reports_errors
from .names import SURVEY_TEXT
from .texts import write_text


class UWSTEREO_OT_survey(CliJobOperator, bpy.types.Operator):
    """Run every pair of the survey folder on Dask (a local cluster, or a scheduler's): dense surfaces and measurements of the detections (Esc cancels; a rerun goes on where it stopped). Undo restores the scene (the summary text); the files written stay on disk"""

    bl_idname = "uw_stereo.survey"
    bl_label = "Run Survey"
    bl_options = {'REGISTER', 'UNDO'}  # noqa: RUF012 (Blender's own class attribute, read at registration)
    job_label = "survey"

    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False,
                                      description="Replace the outputs of another survey or other settings")

    @classmethod
    def poll(cls, context):
        return bool(context.scene.uw_stereo.survey_folder) and not cls.job_running()

    def draw(self, context):
        redo_note(self.layout)

    def command(self, context):
        s = context.scene.uw_stereo  # the survey's own rig file is used (survey.json), not the scene's
        args = ["survey", bpy.path.abspath(s.survey_folder), "--out", bpy.path.abspath(s.survey_out)]
        if s.survey_scheduler.strip():
            args += ["--scheduler", s.survey_scheduler.strip()]
        elif s.survey_workers > 0:
            args += ["--workers", str(s.survey_workers)]
        return args + (["--overwrite"] if self.overwrite else [])

    @reports_errors(also=(OSError,), prefix="the survey ran but its summary cannot be read: ")
    def done(self, context, lines):
        out = Path(bpy.path.abspath(context.scene.uw_stereo.survey_out))
        summary = (out / "summary.md").read_text(encoding="utf-8")
        write_text(SURVEY_TEXT, summary)
        self.report({'INFO'}, (lines[-1] if lines else "survey finished") + f"; summary in text '{SURVEY_TEXT}'")
        return {'FINISHED'}


classes = (UWSTEREO_OT_survey,)
