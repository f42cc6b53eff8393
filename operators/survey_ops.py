"""The survey operators: every pair of a survey folder (survey.json) through
``python -m uw_stereo_addon survey`` on a Dask cluster (:class:`cli_job.CliJobOperator`: the pairs
done, the rate and the time left in the header, Esc cancels; a rerun goes on where it stopped; the
summary kept in the text "UW Stereo Survey.md"); loading a survey's surfaces without freezing
Blender (a pair per timer tick, each decimated for viewing, one collection "UW Survey" with a child
per pair, only the chosen pair shown; each set's fused model, where the survey made one, in "UW
Survey Models" at its Z-up world coordinates); and the chosen pair's surface at full resolution."""

import csv
from pathlib import Path

import bpy

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.io.ply import read_ply
from ..uw_stereo_addon.reconstruction.decimation import decimate
from .cli_job import CliJobOperator, redo_note
from .errors import reports_errors
from .meshes import new_mesh
from .names import SURVEY, SURVEY_MODELS, SURVEY_TEXT, survey_model, survey_surface
from .reconstruct_ops import add_surface, show_surface
from .texts import write_text

#: a set model's preview: at most this many times the preview vertices of a pair
MODEL_PREVIEW = 20


def survey_pairs(out: Path) -> list[dict]:
    """The rows of a survey output's pairs.csv (set, pair, points, ...), in order."""
    path = out / "pairs.csv"
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise UWStereoError(f"{out}: not a finished survey output (no readable pairs.csv: {e})") from None
    if not rows or not {"set", "pair", "points"} <= set(rows[0]):
        raise UWStereoError(f"{path}: not a survey's pairs table (set, pair, points)")
    return rows


def show_survey_pair(settings, context) -> None:
    """The survey list's update: show the chosen pair's surface alone."""
    if 0 <= settings.survey_active < len(settings.survey_pairs):
        show_surface(context.scene, settings.survey_pairs[settings.survey_active].name, parent_name=SURVEY)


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


class UWSTEREO_OT_load_survey(bpy.types.Operator):
    """Load a survey output's surfaces, each decimated for viewing (one pair per moment: Blender stays responsive; Esc stops, keeping what is loaded)"""

    bl_idname = "uw_stereo.load_survey"
    bl_label = "Load Survey"
    bl_options = {'REGISTER', 'UNDO'}  # noqa: RUF012 (Blender's own class attribute, read at registration)

    _timer = None
    _todo = None

    @classmethod
    def poll(cls, context):
        return bool(context.scene.uw_stereo.survey_out)

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        out = Path(bpy.path.abspath(s.survey_out))
        self._todo = [r for r in survey_pairs(out) if int(r["points"] or 0) > 0]
        self._todo += [{"model": p.parent.name} for p in sorted((out / "model").glob("*/merged_mesh.ply"))]
        self._out, self._loaded, self._models = out, 0, 0
        s.survey_pairs.clear()
        if bpy.app.background:  # headless: all at once
            while self._todo:
                self._load_next(context)
            return self._finish(context)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    @reports_errors
    def modal(self, context, event):
        if event.type == 'ESC':
            self._stop(context)
            self.report({'WARNING'}, f"Stopped: {self._loaded} pair(s) loaded")
            return self._finish(context)
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        try:
            self._load_next(context)
        except BaseException:  # reported by reports_errors; the timer and the header go first
            self._stop(context)
            raise
        if context.area:
            context.area.header_text_set(f"UW Stereo: loading the survey, {self._loaded} pair(s), "
                                         f"{len(self._todo)} to go (Esc stops)")
        if self._todo:
            return {'RUNNING_MODAL'}
        self._stop(context)
        return self._finish(context)

    def _load_next(self, context):
        s = context.scene.uw_stereo
        row = self._todo.pop(0)
        if "model" in row:
            self._load_model(context, row["model"])
            return
        path = self._out / "pairs" / row["set"] / (Path(row["pair"]).stem + ".ply")
        vertices, faces, sigma = read_ply(path, sigma=True)
        light = decimate(vertices, faces, s.survey_preview_points)
        name = survey_surface(row["set"], row["pair"])
        obj = add_surface(context.scene, name, path, light.points, light.faces, parent_name=SURVEY,
                          sigma=None if sigma is None else light.mean_of(sigma))
        obj["uw_stereo_decimation_error_mm"] = light.max_error_m * 1e3
        item = s.survey_pairs.add()
        item.name, item.left = name, str(path)
        self._loaded += 1

    def _load_model(self, context, set_name: str):
        """A set's model (survey.model: its fused mesh, else the pairs' merged mesh) as one object in
        SURVEY_MODELS, decimated to MODEL_PREVIEW times the preview vertices; its vertices are Z-up
        world coordinates already: no parent."""
        folder = self._out / "model" / set_name
        path = folder / "fused_mesh.ply" if (folder / "fused_mesh.ply").is_file() else folder / "merged_mesh.ply"
        vertices, faces = read_ply(path)
        light = decimate(vertices, faces, MODEL_PREVIEW * context.scene.uw_stereo.survey_preview_points)
        name = survey_model(set_name)
        old = bpy.data.objects.get(name)
        if old is not None:  # the same set's model loaded before
            old_mesh = old.data
            bpy.data.objects.remove(old)
            if old_mesh is not None and old_mesh.users == 0:
                bpy.data.meshes.remove(old_mesh)
        mesh = new_mesh(name, light.points, light.faces)
        mesh.validate()
        obj = bpy.data.objects.new(name, mesh)
        coll = bpy.data.collections.get(SURVEY_MODELS)
        if coll is None:
            coll = bpy.data.collections.new(SURVEY_MODELS)
            context.scene.collection.children.link(coll)
        coll.objects.link(obj)
        obj["uw_stereo_surface"] = str(path)
        obj["uw_stereo_decimation_error_mm"] = light.max_error_m * 1e3
        self._models += 1

    def _stop(self, context):
        context.window_manager.event_timer_remove(self._timer)
        if context.area:
            context.area.header_text_set(None)

    def _finish(self, context):
        s = context.scene.uw_stereo
        if len(s.survey_pairs):
            s.survey_active = 0
            show_survey_pair(s, context)
        models = f", and {self._models} set model(s) in '{SURVEY_MODELS}' (Z-up world)" if self._models else ""
        self.report({'INFO'}, f"Loaded {self._loaded} pair surface(s), each at most {s.survey_preview_points} "
                              f"vertices{models}; Full Resolution loads the chosen pair whole")
        return {'FINISHED'}


class UWSTEREO_OT_survey_full_surface(bpy.types.Operator):
    """Replace the chosen survey pair's decimated surface by the whole one from its PLY file"""

    bl_idname = "uw_stereo.survey_full_surface"
    bl_label = "Full Resolution"
    bl_options = {'REGISTER', 'UNDO'}  # noqa: RUF012 (Blender's own class attribute, read at registration)

    @classmethod
    def poll(cls, context):
        s = context.scene.uw_stereo
        return 0 <= s.survey_active < len(s.survey_pairs)

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        item = s.survey_pairs[s.survey_active]
        vertices, faces, sigma = read_ply(item.left, sigma=True)
        obj = add_surface(context.scene, item.name, Path(item.left), vertices, faces, parent_name=SURVEY, sigma=sigma)
        obj["uw_stereo_decimation_error_mm"] = 0.0
        self.report({'INFO'}, f"{item.name}: {len(vertices)} vertices, {len(faces)} triangles")
        return {'FINISHED'}


classes = (UWSTEREO_OT_survey, UWSTEREO_OT_load_survey, UWSTEREO_OT_survey_full_surface)
