"""The planner in the viewport: the predicted precision of the scene's virtual rig
(planning.precision.predict_volume) as coloured slices through its working volume, with a legend.

What :class:`UWSTEREO_OT_plan_precision` puts into the file, all in the collection "UW Plan"
(names.PLAN_COLLECTION) inside the rig's collection, replaced as a whole on each run:

- a mesh object per slice (planning.slices.plan_slices): quads between grid points where the shown
  quantity is defined, with the attributes PLAN_POINT_VALUE (point, mm: the prediction there),
  PLAN_VALUE (face, mm: the mean of its four corners) and PLAN_COLOUR (corner, the face's colour on
  the ramp of planning.slices.ramp_colours), and the material PLAN_MATERIAL that shows it;
- the legend (planning.slices.legend): a colour bar of swatches with the same attributes, and text
  objects giving their values and the quantity's name.

Every object is a child of "UW Left Frame": its local coordinates are the rig frame's (x right, y
down, z forward, metres), so Blender's world is reached by the rig builder's one transform (the left
frame's matrix_world), as for reconstruct_ops' surfaces. What the planner created carries the custom
property ``uw_plan``; nothing else is ever removed.
"""

import bpy
import numpy as np
from mathutils import Matrix

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.planning.precision import Grid, predict_volume
from ..uw_stereo_addon.planning.slices import legend, plan_slices, ramp_colours, shown_field, summary
from .errors import reports_errors
from .meshes import new_mesh
from .names import (
    LEFT_FRAME,
    PLAN_COLLECTION,
    PLAN_COLOUR,
    PLAN_LEGEND,
    PLAN_MATERIAL,
    PLAN_POINT_VALUE,
    PLAN_TITLE,
    PLAN_VALUE,
    RIG_ROOT,
    plan_label,
    plan_slice,
)
from .node_trees import node_tree
from .rig_reader import read_rig

PLAN_PROPERTY = "uw_plan"


def _ranges(text: str) -> list[float]:
    """The Range Slices setting: metres separated by spaces or commas (empty: none)."""
    try:
        return [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise UWStereoError(f"range slices: '{text}' is not a list of ranges in metres (e.g. 1 2.5)") from None


def _check_plan_collection() -> None:
    """Refuse (before anything is deleted) when the plan collection holds an object the planner did
    not make: replacing the collection would delete it."""
    coll = bpy.data.collections.get(PLAN_COLLECTION)
    strangers = [o.name for o in coll.all_objects if not o.get(PLAN_PROPERTY)] if coll is not None else []
    if strangers or (coll is not None and coll.children):
        what = f"object '{strangers[0]}'" if strangers else f"collection '{coll.children[0].name}'"
        raise UWStereoError(f"{what} in the '{PLAN_COLLECTION}' collection is not the planner's; move it out first")


def _remove_plan() -> None:
    """Delete the plan collection, its objects and their data, and the planner's unused materials."""
    coll = bpy.data.collections.get(PLAN_COLLECTION)
    if coll is not None:
        for obj in list(coll.objects):
            data = obj.data
            bpy.data.objects.remove(obj)
            if data is not None and data.users == 0:
                (bpy.data.meshes if isinstance(data, bpy.types.Mesh) else bpy.data.curves).remove(data)
        bpy.data.collections.remove(coll)
    for mat in [m for m in bpy.data.materials if m.get(PLAN_PROPERTY) and m.users == 0]:
        bpy.data.materials.remove(mat)


def _colour_material() -> bpy.types.Material:
    """An emission of the mesh's PLAN_COLOUR attribute: the ramp's exact colours, with no lights."""
    mat = bpy.data.materials.new(PLAN_MATERIAL)
    mat[PLAN_PROPERTY] = True
    tree = node_tree(mat)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    attribute = nodes.new("ShaderNodeAttribute")
    attribute.attribute_type = 'GEOMETRY'
    attribute.attribute_name = PLAN_COLOUR
    emission = nodes.new("ShaderNodeEmission")
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(attribute.outputs["Color"], emission.inputs["Color"])
    links.new(emission.outputs["Emission"], out.inputs["Surface"])
    return mat


def _add(coll, frame, name: str, data, local=None) -> bpy.types.Object:
    """A new object of the plan in ``coll``, a child of ``frame`` at ``local`` (4 x 4, rig frame; identity)."""
    obj = bpy.data.objects.new(name, data)
    coll.objects.link(obj)
    obj.parent = frame
    obj.matrix_parent_inverse = Matrix.Identity(4)
    obj.matrix_basis = Matrix.Identity(4) if local is None else Matrix([list(map(float, r)) for r in local])
    obj[PLAN_PROPERTY] = True
    return obj


def _coloured_quads(name: str, vertices, faces, point_values, face_values, lo: float, hi: float, material):
    """A mesh of quads ``faces`` (F, 4) on ``vertices`` (V, 3) m, with the plan's three attributes."""
    mesh = new_mesh(name, vertices, faces)
    mesh.attributes.new(PLAN_POINT_VALUE, 'FLOAT', 'POINT').data.foreach_set(
        "value", np.asarray(point_values, np.float32))
    mesh.attributes.new(PLAN_VALUE, 'FLOAT', 'FACE').data.foreach_set("value", np.asarray(face_values, np.float32))
    colours = mesh.color_attributes.new(PLAN_COLOUR, 'FLOAT_COLOR', 'CORNER')
    corner_colours = np.repeat(ramp_colours(face_values, lo, hi), 4, axis=0)  # loops are face by face
    colours.data.foreach_set("color", corner_colours.astype(np.float32).ravel())
    mesh.color_attributes.active_color = colours
    mesh.materials.append(material)
    return mesh


def _text(name: str, body: str, size_m: float) -> bpy.types.TextCurve:
    curve = bpy.data.curves.new(name, 'FONT')
    curve.body = body
    curve.size = size_m
    curve.align_y = 'CENTER'
    return curve


class UWSTEREO_OT_plan_precision(bpy.types.Operator):
    """Predict the rig's precision over the Plan grid and show it as coloured slices in front of the cameras"""

    bl_idname = "uw_stereo.plan_precision"
    bl_label = "Show Predicted Precision"
    bl_options = {'REGISTER', 'UNDO'}  # noqa: RUF012 (Blender's own class attribute, read at registration)

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        root = bpy.data.objects.get(RIG_ROOT)
        if root is None:
            raise UWStereoError(f"no virtual rig in this file ('{RIG_ROOT}'): build it first (Rig & Render > "
                                f"Build Virtual Rig)")
        ranges = _ranges(s.plan_ranges)
        rig, _ = read_rig(root)
        grid = Grid(x_m=tuple(s.plan_x_m), y_m=tuple(s.plan_y_m), z_m=tuple(s.plan_z_m), shape=tuple(s.plan_points))
        prediction = predict_volume(rig, grid, pixel_sigma=s.plan_pixel_sigma, length_m=s.plan_length_mm / 1e3)
        field, title, share = shown_field(prediction, s.plan_quantity)
        slices = plan_slices(rig, grid, prediction.fields[field], ranges_m=ranges)
        shown = [sl for sl in slices if len(sl.faces)]
        if not shown:
            raise UWStereoError("no slice crosses the part of the grid both cameras see: move the ranges or the "
                                "range slices to where the cameras look")
        _check_plan_collection()

        _remove_plan()
        coll = bpy.data.collections.new(PLAN_COLLECTION)
        root.users_collection[0].children.link(coll)
        frame = bpy.data.objects[LEFT_FRAME]
        material = _colour_material()
        lo = min(float(sl.face_values.min()) for sl in shown)
        hi = max(float(sl.face_values.max()) for sl in shown)
        for sl in shown:
            name = plan_slice(sl.label)
            _add(coll, frame, name, _coloured_quads(name, sl.vertices, sl.faces, sl.vertex_values, sl.face_values,
                                                    lo, hi, material))
        horizontal = slices[0]  # plan_slices' first: the legend lies in its plane
        bar = legend(grid, lo, hi, f"{title}, mm ({share})", plane_y_m=horizontal.position_m)
        _add(coll, frame, PLAN_LEGEND, _coloured_quads(PLAN_LEGEND, bar.vertices, bar.faces,
                                                       np.repeat(bar.values, 4), bar.values, lo, hi, material))
        place = np.eye(4)
        place[:3, :3] = bar.text_rotation
        for k, (label, position) in enumerate(zip(bar.labels, bar.label_positions)):
            place[:3, 3] = position
            _add(coll, frame, plan_label(k), _text(plan_label(k), label, bar.text_size_m), place)
        place[:3, 3] = bar.title_position
        _add(coll, frame, PLAN_TITLE, _text(PLAN_TITLE, bar.title, bar.text_size_m), place)

        s.plan_summary = summary(prediction, field, title, share)
        missed = [sl.label for sl in slices if not len(sl.faces)]
        if missed:
            self.report({'WARNING'}, f"{s.plan_summary}; no point of the {', '.join(missed)} slice(s) is seen by "
                                     f"both cameras")
        else:
            self.report({'INFO'}, s.plan_summary)
        return {'FINISHED'}


classes = (UWSTEREO_OT_plan_precision,)
