"""The planner in the viewport (uw_stereo.plan_precision): slices where both cameras see, through
the rig's one transform, carrying the core's own prediction; the legend's range; replacement on a
rerun; clear refusals that leave the file as it was; the Plan panel."""

import numpy as np
import pytest
from conftest import REPO, bpy, core, extension
from test_extension import _draw

StereoRig = core().StereoRig
precision, slices = core("planning.precision"), core("planning.slices")
names, plan_ops = extension("names"), extension("plan_ops")
SAMPLE_RIG = REPO / "sample_projects" / "flat_port_pair" / "rig.json"
LABELS = 6  # the legend's values


def build_rig():
    """The sample rig, built and moved away from the world's origin (the plan must follow it)."""
    assert bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG)) == {'FINISHED'}
    assert bpy.ops.uw_stereo.build_rig() == {'FINISHED'}
    root = bpy.data.objects[names.RIG_ROOT]
    root.location, root.rotation_euler = (0.4, -1.0, 0.3), (0.3, -0.2, 1.1)
    bpy.context.view_layer.update()
    return StereoRig.load_json(SAMPLE_RIG)


def core_prediction(rig):
    """What the core predicts for the scene's Plan settings, and the shown field's name, title and share."""
    s = bpy.context.scene.uw_stereo
    grid = precision.Grid(x_m=tuple(s.plan_x_m), y_m=tuple(s.plan_y_m), z_m=tuple(s.plan_z_m),
                          shape=tuple(s.plan_points))
    prediction = precision.predict_volume(rig, grid, pixel_sigma=s.plan_pixel_sigma, length_m=s.plan_length_mm / 1e3)
    return prediction, *slices.shown_field(prediction, s.plan_quantity)


def plan_objects() -> dict:
    return {o.name: o for o in bpy.data.collections[names.PLAN_COLLECTION].objects}


def rig_frame_vertices(obj) -> np.ndarray:
    """(V, 3) m: the mesh's vertices in Blender's world, mapped back to the rig frame by the inverse
    of the rig's transform (the left frame's matrix_world, the rig builder's placement)."""
    co = np.empty(3 * len(obj.data.vertices), np.float32)
    obj.data.vertices.foreach_get("co", co)
    world = np.array(obj.matrix_world) @ np.c_[co.reshape(-1, 3), np.ones(len(co) // 3)].T
    rig_from_world = np.linalg.inv(np.array(bpy.data.objects[names.LEFT_FRAME].matrix_world))
    return (rig_from_world @ world)[:3].T


def grid_index(grid, X) -> np.ndarray:
    """(V, 3) int: the grid point nearest each point (V, 3) m of the rig frame."""
    return np.rint((X - [grid.x_m[0], grid.y_m[0], grid.z_m[0]]) / grid.spacing_m).astype(int)


def attribute(mesh, name, key="value", width=1) -> np.ndarray:
    data = mesh.attributes[name].data
    out = np.empty(len(data) * width, np.float32)
    data.foreach_get(key, out)
    return out.reshape(-1, width) if width > 1 else out


def faces(mesh) -> np.ndarray:
    loops = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    assert all(p.loop_total == 4 for p in mesh.polygons)
    return loops.reshape(-1, 4)


def run_plan():
    assert bpy.ops.uw_stereo.plan_precision() == {'FINISHED'}


def refused(match):
    """The operator refuses: an ERROR report naming the problem and CANCELLED, both through bpy.ops
    and through execute itself (whose return value bpy.ops hides behind the error)."""
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.uw_stereo.plan_precision()
    reports = []
    stand_in = type("Operator", (), {"report": lambda self, kind, text: reports.append((kind, text))})()
    assert plan_ops.UWSTEREO_OT_plan_precision.execute(stand_in, bpy.context) == {'CANCELLED'}
    assert len(reports) == 1 and reports[0][0] == {'ERROR'}


def test_slices_lie_where_both_cameras_see_and_carry_the_cores_prediction(addon):
    rig = build_rig()
    s = bpy.context.scene.uw_stereo
    s.plan_ranges = "2.5 3.5"
    assert _draw(bpy.types.UWSTEREO_PT_plan)[-1] == ("operator", "uw_stereo.plan_precision")  # no summary yet
    run_plan()
    prediction, field, title, share = core_prediction(rig)
    assert field == "length_worst_pixels_mm" and share == "pixels only"  # the sample rig has no covariance
    grid, values = prediction.grid, prediction.fields[field]
    coll = bpy.data.collections[names.PLAN_COLLECTION]
    assert coll.name in bpy.data.collections[names.RIG_COLLECTION].children  # under the rig
    objects = plan_objects()
    slice_names = [names.plan_slice(label) for label in ("horizontal", "vertical", "range 2.5 m", "range 3.5 m")]
    assert set(objects) == {*slice_names, names.PLAN_LEGEND, names.PLAN_TITLE, *map(names.plan_label, range(LABELS))}
    assert all(o.parent == bpy.data.objects[names.LEFT_FRAME] for o in objects.values())

    shown = []
    for name, axis in zip(slice_names, (1, 0, 2, 2)):
        mesh = objects[name].data
        X = rig_frame_vertices(objects[name])
        # every vertex is seen by both cameras, inside both images (the exact refractive projection)
        left, right = rig.left.project(X), rig.right.project(rig.right_from_left(X))
        assert np.all(left.valid & rig.left.pinhole.in_image(left.pixels)), name
        assert np.all(right.valid & rig.right.pinhole.in_image(right.pixels)), name
        # each vertex is a grid point of one plane, and holds the core's value there
        index = grid_index(grid, X)
        np.testing.assert_allclose(X, np.stack([grid.axes()[k][index[:, k]] for k in range(3)], -1), atol=2e-6)
        assert len(np.unique(index[:, axis])) == 1, name
        expected = values[tuple(index.T)]
        np.testing.assert_allclose(attribute(mesh, names.PLAN_POINT_VALUE), expected, rtol=1e-6)
        face_values = attribute(mesh, names.PLAN_VALUE)
        np.testing.assert_allclose(face_values, expected[faces(mesh)].mean(axis=1), rtol=1e-6)
        shown.append(face_values)
        assert mesh.color_attributes.active_color_name == names.PLAN_COLOUR
        assert mesh.materials[0].name == names.PLAN_MATERIAL
    centre_x = rig.left_from_right(np.zeros(3))[0] / 2
    assert np.unique(rig_frame_vertices(objects[slice_names[0]])[:, 1]) == pytest.approx(
        grid.axes()[1][np.argmin(np.abs(grid.axes()[1]))], abs=2e-6)  # through the cameras' height, y = 0
    assert np.unique(rig_frame_vertices(objects[slice_names[1]])[:, 0]) == pytest.approx(
        grid.axes()[0][np.argmin(np.abs(grid.axes()[0] - centre_x))], abs=2e-6)  # through the rig's mid-line

    # colours: one per face, on the ramp between the legend's ends, which are the shown extremes
    lo, hi = min(v.min() for v in shown), max(v.max() for v in shown)
    mesh = objects[slice_names[0]].data
    colours = attribute(mesh, names.PLAN_COLOUR, "color", 4).reshape(-1, 4, 4)
    assert np.all(colours == colours[:, :1])
    np.testing.assert_allclose(colours[:, 0], slices.ramp_colours(attribute(mesh, names.PLAN_VALUE), lo, hi),
                               atol=1e-6)
    labels = [objects[names.plan_label(k)].data.body for k in range(LABELS)]
    assert all(label.endswith(" mm") for label in labels)
    assert float(labels[0].split()[0]) == pytest.approx(lo, rel=5e-3)
    assert float(labels[-1].split()[0]) == pytest.approx(hi, rel=5e-3)
    assert objects[names.PLAN_TITLE].data.body == f"{title}, mm ({share})" and "worst orientation" in title
    legend_x = rig_frame_vertices(objects[names.PLAN_LEGEND])[:, 0]
    assert legend_x.min() > grid.x_m[1]  # beside the volume
    assert s.plan_summary == slices.summary(prediction, field, title, share)
    drawn = _draw(bpy.types.UWSTEREO_PT_plan)
    assert ("label", s.plan_summary.split("; ")[1], 'NONE') in drawn


def test_a_rerun_replaces_the_plan_and_an_empty_slice_is_left_out(addon):
    build_rig()
    run_plan()
    before = set(plan_objects())
    counts = (len(bpy.data.meshes), len(bpy.data.curves), len(bpy.data.materials), len(bpy.data.collections))
    run_plan()
    assert set(plan_objects()) == before  # the same names: nothing left over, nothing numbered .001
    assert (len(bpy.data.meshes), len(bpy.data.curves), len(bpy.data.materials), len(bpy.data.collections)) == counts
    s = bpy.context.scene.uw_stereo
    s.plan_ranges = "1 3"  # no 500 mm length fits in every orientation at 1 m (a warning, not an error)
    run_plan()
    assert set(plan_objects()) == before | {names.plan_slice("range 3 m")}
    s.plan_ranges = ""
    run_plan()
    assert set(plan_objects()) == before
    assert bpy.ops.uw_stereo.build_rig(replace_existing=True) == {'FINISHED'}  # takes the plan's objects along
    run_plan()
    assert set(plan_objects()) == before and names.PLAN_COLLECTION in bpy.data.collections[names.RIG_COLLECTION].children
    assert not [c.name for c in bpy.data.collections if c.name.startswith(f"{names.PLAN_COLLECTION}.")]


def test_a_rig_with_its_calibration_covariance_shows_the_total(addon, tmp_path):
    rig = StereoRig.load_json(SAMPLE_RIG)
    cov = {"names": ["n_water", "rig.tx_m"], "matrix": [[1e-6, 0.0], [0.0, 1e-8]]}
    with_cov = StereoRig.from_dict({**rig.to_dict(), "metadata": {**rig.metadata, "parameter_covariance": cov}})
    path = with_cov.save_json(tmp_path / "rig.json")
    assert bpy.ops.uw_stereo.load_rig(filepath=str(path)) == {'FINISHED'}
    assert bpy.ops.uw_stereo.build_rig() == {'FINISHED'}
    s = bpy.context.scene.uw_stereo
    s.plan_quantity = 'depth'
    run_plan()
    prediction, field, _, _ = core_prediction(with_cov)
    assert field == "depth_total_mm" and s.plan_summary.endswith("(pixels + calibration)")
    vertical = plan_objects()[names.plan_slice("vertical")]
    index = grid_index(prediction.grid, rig_frame_vertices(vertical))
    np.testing.assert_allclose(attribute(vertical.data, names.PLAN_POINT_VALUE),
                               prediction.fields[field][tuple(index.T)], rtol=1e-6)


def test_refusals_create_nothing_and_keep_the_last_plan(addon):
    refused("no virtual rig in this file")  # an empty file
    assert names.PLAN_COLLECTION not in bpy.data.collections
    build_rig()
    s = bpy.context.scene.uw_stereo
    s.plan_x_m = (2.0, -2.0)
    refused(r"grid x: expected low < high")
    assert names.PLAN_COLLECTION not in bpy.data.collections and not bpy.data.curves
    s.plan_x_m = (-2.0, 2.0)
    run_plan()
    kept = {name: obj.as_pointer() for name, obj in plan_objects().items()}
    for setting, value, match in (("plan_z_m", (3.0, 1.0), "grid z: expected low < high"),
                                  ("plan_points", (128, 128, 128), "at most"),
                                  ("plan_ranges", "1 two", "range slices: '1 two'"),
                                  ("plan_ranges", "9", "does not hold the slice at z = 9.000 m"),
                                  ("plan_y_m", (0.5, 1.5), "does not hold the slice at y = 0.000 m")):
        before = getattr(s, setting)
        before = tuple(before) if not isinstance(before, str) else before
        setattr(s, setting, value)
        refused(match)
        setattr(s, setting, before)
        assert {name: obj.as_pointer() for name, obj in plan_objects().items()} == kept, setting
    s.plan_x_m, s.plan_z_m = (20.0, 21.0), (0.5, 1.0)  # beside the rig, where no camera looks
    refused("seen by both cameras")
    s.plan_x_m, s.plan_z_m = (-2.0, 2.0), (0.2, 4.0)
    # an object of the user's in the plan's collection is never deleted
    mine = bpy.data.objects.new("Mine", None)
    bpy.data.collections[names.PLAN_COLLECTION].objects.link(mine)
    refused("object 'Mine' in the 'UW Plan' collection is not the planner's")
    assert "Mine" in plan_objects() and len(plan_objects()) == len(kept) + 1
