"""The reconstruction operators: the dense surface of the active imported pair (``python -m
uw_stereo_addon reconstruct``) and all imported pairs in one model (``... sfm``: COLMAP poses,
exact points), each through :class:`cli_job.CliJobOperator` (progress, Esc cancels) and loaded as a mesh in the collection "UW Reconstruction", placed in the left camera's frame
("UW Left Frame", when the rig is built; for a model, the reference pair's). The model measurements
(Measure panel) work on them."""

from pathlib import Path

import bpy
from mathutils import Matrix

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.io.ply import read_ply
from . import names
from .cli_job import CliJobOperator
from .errors import reports_errors
from .meshes import add_sigma, new_mesh
from .names import LEFT_FRAME, RECONSTRUCTION


def set_name(pair) -> str:
    """The name of the set an imported pair comes from: the folder holding left/ and right/, or the
    one folder of a name-pattern import."""
    folder = Path(pair.left).parent
    return folder.parent.name if folder.name in ("left", "right") else folder.name


def _output(s, relative: Path) -> Path:
    """An absolute output path under the scene's reconstruction folder (the CLI runs elsewhere)."""
    return (Path(bpy.path.abspath(s.reconstruct_dir)) / relative).resolve()


def add_surface(scene, name: str, path: Path, vertices, faces, *, parent_name: str = RECONSTRUCTION, sigma=None):
    """The surface as the mesh object ``name`` in the left camera's frame, in a collection of its
    own (also ``name``) inside ``parent_name`` (RECONSTRUCTION; a survey's: SURVEY), and the only
    surface of that parent shown (:func:`show_surface`); with its vertices' ``sigma`` (m, NaN: none)
    as attributes (:func:`meshes.add_sigma`). An object of that name, the same pair's older
    surface, is replaced."""
    old = bpy.data.objects.get(name)
    if old is not None:
        old_mesh = old.data
        bpy.data.objects.remove(old)
        if old_mesh is not None and old_mesh.users == 0:
            bpy.data.meshes.remove(old_mesh)
    mesh = new_mesh(name, vertices, faces)
    mesh.validate()
    if sigma is not None:
        add_sigma(mesh, sigma)
    obj = bpy.data.objects.new(name, mesh)
    parent = bpy.data.collections.get(parent_name)
    if parent is None:
        parent = bpy.data.collections.new(parent_name)
        scene.collection.children.link(parent)
    coll = parent.children.get(name)
    if coll is None:
        coll = bpy.data.collections.new(name)
        parent.children.link(coll)
    coll.objects.link(obj)
    frame = bpy.data.objects.get(LEFT_FRAME)
    if frame is not None:
        obj.parent = frame
        obj.matrix_parent_inverse = Matrix.Identity(4)
    obj["uw_stereo_surface"] = str(path)
    show_surface(scene, name, parent_name=parent_name)
    return obj


def _layer_collection(layer, name: str):
    """The layer collection of the collection ``name`` under ``layer`` (depth first), or None."""
    if layer.collection.name == name:
        return layer
    for child in layer.children:
        found = _layer_collection(child, name)
        if found is not None:
            return found
    return None


def show_surface(scene, name: str, *, parent_name: str = RECONSTRUCTION) -> bool:
    """Show the surface collection ``name`` and hide the other surfaces' of its parent (each pair's
    surface lies in its own left camera frame: shown together they would sit on top of each other).
    False when there is no surface of that name (nothing changes)."""
    parent = bpy.data.collections.get(parent_name)
    if parent is None or parent.children.get(name) is None:
        return False
    for view_layer in scene.view_layers:
        for coll in parent.children:
            layer = _layer_collection(view_layer.layer_collection, coll.name)
            if layer is not None:
                layer.hide_viewport = coll.name != name
    for coll in parent.children:
        coll.hide_render = coll.name != name
    return True


def show_active_pair(settings, context) -> None:
    """The active pair's update: show its surface, where it has one."""
    if 0 <= settings.active_pair < len(settings.pairs):
        pair = settings.pairs[settings.active_pair]
        show_surface(context.scene, names.surface(set_name(pair), pair.name))


class UWSTEREO_OT_reconstruct(CliJobOperator, bpy.types.Operator):
    """Dense surface of the active pair (semi-global matching, exact refractive triangulation) as a mesh (Esc cancels). Undo removes the mesh; the PLY file written stays on disk"""

    bl_idname = "uw_stereo.reconstruct"
    bl_label = "Reconstruct Pair"
    job_label = "reconstruction"

    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False, description="Replace an existing surface file")

    @classmethod
    def poll(cls, context):
        s = context.scene.uw_stereo
        return (s.rig_text in bpy.data.texts and 0 <= s.active_pair < len(s.pairs)) and not cls.job_running()

    def command(self, context):
        s = context.scene.uw_stereo
        rig = self.scene_rig(context, s.reconstruct_near, s.reconstruct_far, s.reconstruct_dir)
        pair = s.pairs[s.active_pair]
        # fixed now: the user may change the active pair or the folder while the job runs
        self._path = _output(s, Path(set_name(pair)) / (Path(pair.name).stem + ".ply"))
        self._name = names.surface(set_name(pair), pair.name)
        overwrite = self.overwrite or s.reconstruct_overwrite
        if self._path.exists() and not overwrite:
            self.report({'ERROR'}, f"{self._path} exists already: tick Replace Existing to make it again")
            return None
        self._path.parent.mkdir(parents=True, exist_ok=True)
        rig_file = self.private_rig_file(rig)
        return ["reconstruct", "--rig", rig_file, "--left", pair.left, "--right", pair.right,
                "--range", f"{s.reconstruct_near:g}", f"{s.reconstruct_far:g}", "--step", str(s.reconstruct_step),
                "--out", str(self._path)] + (["--overwrite"] if overwrite else [])

    @reports_errors(also=(OSError,), prefix="the reconstruction ran but its surface cannot be read: ")
    def done(self, context, lines):
        path, name = self._path, self._name
        vertices, faces, sigma = read_ply(path, sigma=True)
        add_surface(context.scene, name, path, vertices, faces, sigma=sigma)
        self.report({'INFO'}, f"{name}: {len(vertices)} points, {len(faces)} triangles ({path})"
                    + ("" if sigma is None else "; its sigmas are the colour attribute sigma_colour"))
        return {'FINISHED'}


def set_folder(s) -> tuple[str, list[str]]:
    """(the imported set's folder, the CLI's pattern arguments); raises UWStereoError for an import
    that is not one folder (pairs by index or EXIF time come from two folders)."""
    if s.import_mode == 'FOLDERS' and s.import_folder:
        return bpy.path.abspath(s.import_folder), []
    if s.import_mode == 'PATTERN' and s.import_folder:
        return bpy.path.abspath(s.import_folder), ["--pattern", s.import_pattern]
    if s.import_mode == 'VIDEO' and s.video_out:
        return bpy.path.abspath(s.video_out), []
    raise UWStereoError("a multi-pair model needs the set imported as one folder (left/ and right/, name patterns "
                        "or video frames)")


class UWSTEREO_OT_reconstruct_set(CliJobOperator, bpy.types.Operator):
    """All imported pairs into one model: COLMAP on the rectified images with the rig known, points triangulated exactly through the housings (Esc cancels). Undo removes the model's mesh; the model folder (PLY, COLMAP files) stays on disk"""

    bl_idname = "uw_stereo.reconstruct_set"
    bl_label = "Reconstruct Set (COLMAP)"
    job_label = "multi-pair model"

    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False, description="Replace an earlier model")

    @classmethod
    def poll(cls, context):
        s = context.scene.uw_stereo
        return s.rig_text in bpy.data.texts and len(s.pairs) >= 2 and not cls.job_running()

    def command(self, context):
        s = context.scene.uw_stereo
        rig = self.scene_rig(context, s.reconstruct_near, s.reconstruct_far, s.reconstruct_dir)
        folder, pattern = set_folder(s)
        self._out = _output(s, Path(f"model_{Path(folder).name}"))  # fixed now, as the job may outlive the settings
        overwrite = self.overwrite or s.reconstruct_overwrite
        if (self._out / "points.ply").exists() and not overwrite:
            self.report({'ERROR'}, f"{self._out} holds a model already: tick Replace Existing to make it again")
            return None
        rig_file = self.private_rig_file(rig)
        return ["sfm", "--rig", rig_file, "--set", folder, *pattern, "--range", f"{s.reconstruct_near:g}",
                f"{s.reconstruct_far:g}", "--out", str(self._out)] + (["--overwrite"] if overwrite else [])

    @reports_errors(also=(OSError,), prefix="the model was made but cannot be read: ")
    def done(self, context, lines):
        out = self._out
        vertices, faces = read_ply(out / "points.ply")
        name = names.model(out.name.removeprefix('model_'))
        add_surface(context.scene, name, out / "points.ply", vertices, faces)
        self.report({'INFO'}, f"{name}: {len(vertices)} points in the reference pair's left camera frame ({out})")
        return {'FINISHED'}


classes = (UWSTEREO_OT_reconstruct, UWSTEREO_OT_reconstruct_set)
