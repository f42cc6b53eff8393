"""Measurement in Blender, headless: lengths and heights from clicks (operator inputs as
properties), the list in the .blend, quality filters, stale measurements, CSV export, the panel in
every state, and the same numbers as the core and the CLI."""

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import REPO, bpy, core, extension
from test_extension import _draw

example_rig = core("geometry.examples").example_rig
read_columns, write_table = core("io.tables").read_columns, core("io.tables").write_table
measures = core("measurement.measures")
measure_polyline, measure_height = measures.measure_polyline, measures.measure_height
write_image = core("rectification.images").write_image
names = extension("names")

COV = {"names": ["left.interface_distance_m", "right.interface_distance_m", "left.fx"], "matrix": np.diag([1e-6, 1e-6, 0.25]).tolist()}


def clicks(rig, X):
    pl, pr = rig.left.project(X).pixels, rig.right.project(rig.right_from_left(X)).pixels
    return pl, pr, "; ".join(" ".join(f"{v:.6f}" for v in (*a, *b)) for a, b in zip(pl, pr))


@pytest.fixture
def scene(addon, tmp_path):
    rig = replace(example_rig("thick_far"), metadata={"parameter_covariance": COV})
    rig_file = rig.save_json(tmp_path / "rig.json")
    bpy.ops.uw_stereo.load_rig(filepath=str(rig_file))
    bpy.ops.uw_stereo.build_rig()
    images = []
    for side in ("left", "right"):
        images.append(write_image(tmp_path / f"{side}.png", np.zeros((1200, 1600), np.uint8)))
    return rig, rig_file, images


def test_length_equals_core_and_cli(scene, tmp_path):
    rig, rig_file, (left, right) = scene
    X = np.array([[0.1, 0.05, 2.0], [0.6, 0.05, 2.1]])
    pl, pr, text = clicks(rig, X)
    s = bpy.context.scene.uw_stereo
    s.pixel_sigma = 0.25
    assert bpy.ops.uw_stereo.measure_length(left_image=str(left), right_image=str(right), points=text,
                                            label="bar") == {'FINISHED'}
    item = s.measurements[0]
    expected = measure_polyline(rig, pl, pr, pixel_sigma=0.25)
    assert item.value_mm == pytest.approx(expected.length_m * 1e3, rel=1e-6)  # Blender floats are 32-bit
    assert item.sigma_mm == pytest.approx(expected.sigma_m * 1e3, rel=1e-6)
    assert item.sigma_calibration_mm > 0 and item.value_mm == pytest.approx(np.linalg.norm(X[1] - X[0]) * 1e3, abs=1e-3)
    write_table(tmp_path / "ends.csv", {"xl1": pl[:1, 0], "yl1": pl[:1, 1], "xr1": pr[:1, 0], "yr1": pr[:1, 1],
                                        "xl2": pl[1:, 0], "yl2": pl[1:, 1], "xr2": pr[1:, 0], "yr2": pr[1:, 1]})
    out = subprocess.run([sys.executable, "-m", "uw_stereo_addon", "measure", "--rig", str(rig_file), "--points",
                          str(tmp_path / "ends.csv"), "--pixel-sigma", "0.25", "--out", str(tmp_path / "l.csv")],
                         cwd=REPO, check=False, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    cli = read_columns(tmp_path / "l.csv", ("length_mm", "sigma_mm"))
    assert cli["length_mm"][0] == pytest.approx(item.value_mm, rel=1e-6)
    assert cli["sigma_mm"][0] == pytest.approx(item.sigma_mm, rel=1e-6)
    # its polyline sits in the left camera's frame of the built rig
    obj = next(o for o in bpy.data.objects if o.get("uw_stereo_measurement") == item.uid)
    assert obj.parent.name == names.LEFT_FRAME and len(obj.data.vertices) == 2


def test_bad_clicks_and_quality_filters(scene):
    rig, _, (left, _right) = scene
    s = bpy.context.scene.uw_stereo
    X = np.array([[0.1, 0.05, 2.0], [0.6, 0.05, 2.1]])
    pl, pr, text = clicks(rig, X)
    with pytest.raises(RuntimeError, match="right click 2 at .* is outside the 1600x1200 image"):
        bpy.ops.uw_stereo.measure_length(points=f"{pl[0, 0]} {pl[0, 1]} {pr[0, 0]} {pr[0, 1]}; 10 10 1700 10")
    with pytest.raises(RuntimeError, match="four numbers"):
        bpy.ops.uw_stereo.measure_length(points="1 2 3")
    s.max_sigma_pct = 0.001  # a quality rule stores the measurement and flags it, as a field dataset keeps it
    assert bpy.ops.uw_stereo.measure_length(points=text) == {'FINISHED'}
    failed = extension("measurement_records").failures(bpy.context.scene, s.measurements[0])
    assert len(failed) == 1 and failed[0].startswith("sigma ") and "> 0.001 %" in failed[0]
    s.max_sigma_pct = 2.0
    assert not extension("measurement_records").failures(bpy.context.scene, s.measurements[0])
    shifted = f"{pl[0, 0]} {pl[0, 1]} {pr[0, 0]} {pr[0, 1] + 10}; {pl[1, 0]} {pl[1, 1]} {pr[1, 0]} {pr[1, 1]}"
    s.max_gap_mm = 0.0  # the 10 px slip makes a ray gap: only the epipolar warning is tested here
    assert bpy.ops.uw_stereo.measure_length(points=shifted) == {'FINISHED'}  # warned, stored
    with pytest.raises(RuntimeError, match="the images are 200x100 px, the calibration is for 1600x1200"):
        small = write_image(left.parent / "small.png", np.zeros((100, 200), np.uint8))
        bpy.ops.uw_stereo.measure_length(left_image=str(small), right_image=str(small), points=text)


def test_height_list_export_staleness_and_reload(scene, tmp_path):
    rig, _, (left, right) = scene
    s = bpy.context.scene.uw_stereo
    base = np.array([[0.0, 0.0, 1.5], [0.3, 0.0, 1.6], [0.0, 0.2, 1.5], [0.3, 0.2, 1.6]])
    n = np.cross(base[1] - base[0], base[2] - base[0])
    n /= np.linalg.norm(n)
    apex = base.mean(axis=0) + 0.035 * n * np.sign(-n[2])  # towards the camera
    _, _, text = clicks(rig, np.vstack([apex, base]))
    panel = bpy.types.UWSTEREO_PT_measure
    assert ("label", "No measurements yet", 'INFO') in _draw(panel)
    assert bpy.ops.uw_stereo.measure_height(left_image=str(left), right_image=str(right), points=text) == {'FINISHED'}
    assert s.measurements[0].value_mm == pytest.approx(35.0, abs=1e-3)
    with pytest.raises(RuntimeError, match="3 or more base points"):
        bpy.ops.uw_stereo.measure_height(points="; ".join(text.split("; ")[:3]))
    drawn = _draw(panel)
    assert ("list", "measurements") in drawn and not any(e[0] == "label" and e[2] == 'ERROR' for e in drawn)
    csv = tmp_path / "m.csv"
    assert bpy.ops.uw_stereo.export_measurements(filepath=str(csv)) == {'FINISHED'}
    assert read_columns(csv, ("value_mm",))["value_mm"][0] == pytest.approx(35.0, abs=1e-3)
    with pytest.raises(RuntimeError, match="already exists"):
        bpy.ops.uw_stereo.export_measurements(filepath=str(csv))
    # saved and reopened: the list is there
    blend = tmp_path / "m.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    s = bpy.context.scene.uw_stereo
    assert len(s.measurements) == 1 and s.measurements[0].kind == 'HEIGHT'
    # a replaced calibration and a deleted image make it stale, not lost
    other = replace(rig, T=rig.T + [0.001, 0, 0])
    bpy.ops.uw_stereo.load_rig(filepath=str(other.save_json(tmp_path / "other.json")), replace_existing=True)
    right.unlink()
    labels = [e[1] for e in _draw(panel) if e[0] == "label" and e[2] == 'ERROR']
    assert "made with another calibration (the scene's rig was replaced)" in labels
    assert "right image right.png is missing" in labels
    assert s.measurements[0].value_mm == pytest.approx(35.0, abs=1e-3)
    assert bpy.ops.uw_stereo.remove_measurement() == {'FINISHED'}
    assert len(s.measurements) == 0 and not [o for o in bpy.data.objects if o.get("uw_stereo_measurement")]


def test_measurements_on_a_model(addon):
    s = bpy.context.scene.uw_stereo
    rng = np.random.default_rng(2)
    base = np.column_stack([rng.uniform(0, 0.3, 40), rng.uniform(0, 0.2, 40), np.zeros(40)])
    verts = np.vstack([base, [[0.1, 0.1, 0.025], [0.2, 0.1, 0.040]]])
    mesh = bpy.data.meshes.new("recovered")
    mesh.from_pydata([tuple(v) for v in verts], [], [])
    obj = bpy.data.objects.new("recovered", mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    with pytest.raises(RuntimeError, match="fit a base plane first"):
        bpy.ops.uw_stereo.model_heights()
    for i, v in enumerate(mesh.vertices):
        v.select = i < 40
    assert bpy.ops.uw_stereo.model_plane() == {'FINISHED'}
    assert s.measurements[-1].kind == 'PLANE' and s.measurements[-1].value_mm < 1e-6
    for i, v in enumerate(mesh.vertices):
        v.select = i >= 40
    assert bpy.ops.uw_stereo.model_heights() == {'FINISHED'}
    assert s.measurements[-1].value_mm == pytest.approx(40.0, abs=1e-4)
    assert bpy.ops.uw_stereo.model_length() == {'FINISHED'}
    assert s.measurements[-1].value_mm == pytest.approx(np.linalg.norm(verts[41] - verts[40]) * 1e3, abs=1e-4)
    bpy.data.objects.remove(obj)
    labels = [e[1] for e in _draw(bpy.types.UWSTEREO_PT_measure) if e[0] == "label" and e[2] == 'ERROR']
    assert "object recovered was deleted (the values are kept)" in labels
    with pytest.raises(RuntimeError, match="select a mesh"):
        bpy.ops.uw_stereo.model_length()


def test_refine_needs_the_images(scene):
    rig, _, _ = scene
    _, _, text = clicks(rig, np.array([[0.1, 0.05, 2.0], [0.6, 0.05, 2.1]]))
    with pytest.raises(RuntimeError, match="needs the left and right images"):
        bpy.ops.uw_stereo.measure_length(points=text, refine=True)


def test_click_tool_coordinates_and_panel(scene, tmp_path):
    tool = extension("click_tool")
    px = np.array([[0.0, 0.0], [1599.0, 1199.0], [799.5, 599.5]])
    uv = tool.image_to_view(px, (1600, 1200))
    np.testing.assert_allclose(uv[2], [0.5, 0.5])
    np.testing.assert_allclose(uv[0], [0.5 / 1600, 1 - 0.5 / 1200])
    np.testing.assert_allclose(tool.view_to_image(uv, (1600, 1200)), px, atol=1e-9)
    assert not bpy.ops.uw_stereo.click_points.poll()  # needs an Image Editor and both images
    s = bpy.context.scene.uw_stereo
    _, _, (left, right) = scene
    s.click_left_image, s.click_right_image = str(left), str(right)
    drawn = _draw(bpy.types.UWSTEREO_PT_click)
    assert ("operator", "uw_stereo.click_points") in drawn


def test_export_leaves_unknown_sigmas_empty(addon, tmp_path):
    import csv

    s = bpy.context.scene.uw_stereo
    mesh = bpy.data.meshes.new("m")
    mesh.from_pydata([(0.0, 0.0, 0.0), (0.3, 0.4, 0.0)], [], [])
    obj = bpy.data.objects.new("m", mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    for v in mesh.vertices:
        v.select = True
    assert bpy.ops.uw_stereo.model_length() == {'FINISHED'}
    assert bpy.ops.uw_stereo.export_measurements(filepath=str(tmp_path / "m.csv")) == {'FINISHED'}
    with open(tmp_path / "m.csv") as f:
        row = next(csv.DictReader(f))
    assert float(row["value_mm"]) == pytest.approx(500.0) and row["sigma_mm"] == "" and row["source"] == "m"
    assert len(s.measurements) == 1


def test_height_fitted_to_the_images_equals_the_core(addon, tmp_path):
    """The sample's first dome, clicked at 0.3 px: "Fit Top and Base to the Images" gives the core's
    refined height (photometric.refine_height) and its sigma, within 0.5 mm of the truth."""
    import json

    Pose, StereoRig = core("geometry.poses").Pose, core().StereoRig
    load_grey, Specimens = core("imaging.imagesets").load_grey, core("imaging.specimens").Specimens
    refine_height = core("measurement.photometric").refine_height

    folder = REPO / "sample_projects" / "flat_port_pair" / "specimens"
    gt = json.loads((folder / "ground_truth.json").read_text())
    rig = StereoRig.from_dict(gt["rig"])
    bpy.ops.uw_stereo.load_rig(filepath=str(rig.save_json(tmp_path / "rig.json")))
    image = gt["images"][0]
    pose = Pose(R=np.array(image["left_from_target"]["R"]), t=np.array(image["left_from_target"]["t_m"]))
    X = pose.apply(np.vstack([Specimens().points[2], Specimens().base_ring(2)]))
    pl, pr, _ = clicks(rig, X)
    rng = np.random.default_rng(4)
    pl, pr = pl + rng.normal(0, 0.3, pl.shape), pr + rng.normal(0, 0.3, pr.shape)
    text = "; ".join(" ".join(f"{v:.6f}" for v in (*a, *b)) for a, b in zip(pl, pr))
    left, right = folder / "left" / image["name"], folder / "right" / image["name"]
    assert bpy.ops.uw_stereo.measure_height(left_image=str(left), right_image=str(right), points=text,
                                            fit_images=True) == {'FINISHED'}
    item = bpy.context.scene.uw_stereo.measurements[-1]
    ql, qr, _ = refine_height(rig, load_grey(left), load_grey(right), np.round(pl, 6), np.round(pr, 6))
    expected = measure_height(rig, ql, qr, pixel_sigma=[0.03] * len(ql))
    assert item.value_mm == pytest.approx(expected.height_m * 1e3, rel=1e-6)
    assert item.sigma_mm == pytest.approx(expected.sigma_m * 1e3, rel=1e-5)
    assert abs(item.value_mm - Specimens().heights_m[2] * 1e3) < 0.5
    with pytest.raises(RuntimeError, match="needs the left and right images"):
        bpy.ops.uw_stereo.measure_height(points=text, fit_images=True)
