"""The measurement list as a field dataset in Blender: export and import give the same table, the
list filters and sorts by its fields with the failing quality rules flagged, and a detector's
COCO file of the sample's bar set measures as the core does (and as the clicks do)."""

import json

import numpy as np
import pytest
from conftest import REPO, bpy, core, extension

StereoRig = core("geometry.rig").StereoRig
dataset = core("measurement.dataset")
records = extension("measurement_records")
SAMPLE = REPO / "sample_projects" / "flat_port_pair"


@pytest.fixture
def sample_rig(addon, tmp_path):
    rig = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"])  # the rendered rig, 800x600
    bpy.ops.uw_stereo.load_rig(filepath=str(rig.save_json(tmp_path / "rig.json")))
    return rig


def measured_detections(refine="corner"):
    assert bpy.ops.uw_stereo.import_detections(filepath=str(SAMPLE / "detections.json"),
                                               stereo_set=str(SAMPLE / "bar"), refine=refine) == {'FINISHED'}
    return bpy.context.scene.uw_stereo.measurements


def test_detections_measure_as_the_core_and_the_clicks(sample_rig):
    items = measured_detections()
    core_seeds = core("project.seeds").clicked_from_detections(
        sample_rig, core("measurement.detections").read_detections(SAMPLE / "detections.json"), {"bar": SAMPLE / "bar"},
        refine="corner")
    sigmas = core("project.config").DEFAULT_PIXEL_SIGMA_PX
    expected = core("project.results").measure_clicks(sample_rig, core_seeds, {"bar": SAMPLE / "bar"}, pixel_sigma=sigmas)
    sets = {"bar": SAMPLE / "bar", "specimens": SAMPLE / "specimens"}
    clicked = [c for c in core("project.clicks").read_clicks(SAMPLE / "clicks.csv", sets) if c.set == "bar"]
    by_clicks = core("project.results").measure_clicks(sample_rig, clicked, {"bar": SAMPLE / "bar"}, pixel_sigma=sigmas)
    assert len(items) == 6
    for item, e, c in zip(items, expected, by_clicks):
        assert item.kind == 'LENGTH' and item.source == "detections" and item.pair == e.clicked.pair
        assert item.value_mm == pytest.approx(e.value_mm, abs=1e-3)  # Blender keeps 32-bit floats
        assert item.sigma_mm == pytest.approx(e.sigma_mm, rel=1e-5)
        assert abs(item.value_mm - c.value_mm) < 0.02  # the detections reach the clicks' values
    objects = [o for o in bpy.data.objects if o.get("uw_stereo_measurement")]
    assert len(objects) == 6


def test_export_import_gives_the_same_table(sample_rig, tmp_path):
    items = measured_detections()
    items[0].species, items[0].comment, items[1].number, items[2].frame = "Pagrus auratus", 'a "tagged", one', 3, 125
    first = tmp_path / "a.csv"
    assert bpy.ops.uw_stereo.export_measurements(filepath=str(first)) == {'FINISHED'}
    while len(items):
        bpy.context.scene.uw_stereo.active_measurement = 0
        bpy.ops.uw_stereo.remove_measurement()
    assert bpy.ops.uw_stereo.import_measurements(filepath=str(first)) == {'FINISHED'}
    second = tmp_path / "b.csv"
    assert bpy.ops.uw_stereo.export_measurements(filepath=str(second)) == {'FINISHED'}
    assert second.read_text() == first.read_text()
    again = dataset.read_dataset(second)
    assert again[0].species == "Pagrus auratus" and again[1].number == 3 and again[2].frame == 125
    fish = tmp_path / "fish.csv"
    assert bpy.ops.uw_stereo.export_measurements(filepath=str(fish), table='FISH') == {'FINISHED'}
    header = fish.read_text().splitlines()[0].split(",")
    assert tuple(header) == dataset.FISH_COLUMNS
    assert "Pagrus,auratus" in fish.read_text()
    with pytest.raises(RuntimeError, match="not a uw-stereo measurement table"):
        bpy.ops.uw_stereo.import_measurements(filepath=str(fish))


def test_list_filters_sorts_and_flags(sample_rig):
    items = measured_detections()
    s = bpy.context.scene.uw_stereo
    items[0].label = "fish 1"
    items[0].species = "Chrysophrys"
    values = [it.value_mm for it in items]
    shown, order = records.list_order(bpy.context.scene, items, sort_by='VALUE')
    assert all(shown) and [values[i] for i in order] == sorted(values)
    shown, order = records.list_order(bpy.context.scene, items, sort_by='VALUE', reverse=True)
    assert [values[i] for i in order] == sorted(values, reverse=True)
    shown, _ = records.list_order(bpy.context.scene, items, name="fish")
    assert shown == [True] + [False] * 5
    shown, _ = records.list_order(bpy.context.scene, items, kind='HEIGHT')
    assert not any(shown)
    assert not any(records.list_order(bpy.context.scene, items, failing_only=True)[0])  # all pass by default
    s.max_range_m = 2.5  # the bars at 2.7-3.1 m now fail
    ranges = np.array([it.range_m for it in items])
    shown, _ = records.list_order(bpy.context.scene, items, failing_only=True)
    assert shown == list(ranges > 2.5) and 0 < sum(shown) < 6
    failing = next(it for it, r in zip(items, ranges) if r > 2.5)
    assert records.failures(bpy.context.scene, failing)[0].startswith("range ")
    ul = bpy.types.UWSTEREO_UL_measurements
    assert {"filter_kind", "failing_only", "sort_by"} <= set(ul.bl_rna.properties.keys())


def test_bad_detections_are_reported(sample_rig, tmp_path):
    bad = tmp_path / "d.json"
    bad.write_text(json.dumps({"images": [{"id": 1, "file_name": "elsewhere/left/0000.png"}],
                               "annotations": [{"image_id": 1, "keypoints": [1, 2, 2, 3, 4, 2], "category_id": 1}]}))
    with pytest.raises(RuntimeError, match="is in none of the sets"):
        bpy.ops.uw_stereo.import_detections(filepath=str(bad), stereo_set=str(SAMPLE / "bar"))
    assert len(bpy.context.scene.uw_stereo.measurements) == 0


def test_count_at_a_clicked_point(sample_rig, tmp_path):
    s = bpy.context.scene.uw_stereo
    with pytest.raises(RuntimeError, match="one point clicked in both images, got 2"):
        bpy.ops.uw_stereo.measure_count(points="277.37 368.38 237.02 364.20; 407.18 429.96 372.08 425.28")
    assert bpy.ops.uw_stereo.measure_count(points="277.37 368.38 237.02 364.20", number=4,
                                           species="Pagrus auratus") == {'FINISHED'}
    item = s.measurements[0]
    expected = core("reconstruction.triangulation").triangulate(sample_rig, np.array([[277.37, 368.38]]),
                                                                np.array([[237.02, 364.20]]))
    assert item.kind == 'COUNT' and item.number == 4
    assert item.range_m == pytest.approx(float(np.linalg.norm(expected.points[0])), rel=1e-6)
    fish = tmp_path / "fish.csv"
    assert bpy.ops.uw_stereo.export_measurements(filepath=str(fish), table='FISH') == {'FINISHED'}
    row = dict(zip(dataset.FISH_COLUMNS, fish.read_text().splitlines()[1].split(",")))
    assert row["Length (mm)"] == "" and row["Number"] == "4" and row["Species"] == "auratus"
    assert float(row["Range (mm)"]) == pytest.approx(item.range_m * 1e3, rel=1e-6)


def test_the_survey_operator_runs_the_survey(addon, tmp_path):
    """Headless, the Survey panel's operator runs `survey` on a one-worker local cluster and keeps
    its summary; a folder that is no survey is one error line."""
    folder = tmp_path / "survey"
    folder.mkdir()
    (folder / "bar").symlink_to(SAMPLE / "bar")
    StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"]).save_json(folder / "rig.json")
    (folder / "survey.json").write_text(json.dumps({"kind": "uw_stereo.survey", "rig": "rig.json", "sets": ["bar"],
                                                    "range_m": [1.5, 3.5], "step_px": 4}))
    s = bpy.context.scene.uw_stereo
    s.survey_folder, s.survey_out, s.survey_workers = str(tmp_path / "nothing"), str(tmp_path / "out"), 1
    with pytest.raises(RuntimeError, match="not a uw-stereo survey"):
        bpy.ops.uw_stereo.survey()
    s.survey_folder = str(folder)
    assert bpy.ops.uw_stereo.survey() == {'FINISHED'}
    text = bpy.data.texts[extension("names").SURVEY_TEXT].as_string()
    assert "6 pairs in 1 set(s), 0 failed" in text and len(list((tmp_path / "out" / "pairs" / "bar").glob("*.ply"))) == 6
    # its surfaces load decimated, one shown, the chosen one whole on demand
    s.survey_preview_points = 100
    assert bpy.ops.uw_stereo.load_survey() == {'FINISHED'}
    assert len(s.survey_pairs) == 6
    names_ = extension("names")
    shown = [c.name for c in bpy.data.collections[names_.SURVEY].children if not c.hide_render]
    assert shown == [s.survey_pairs[0].name]
    for item in s.survey_pairs:
        assert 3 <= len(bpy.data.objects[item.name].data.vertices) <= 100
    s.survey_active = 2
    assert [c.name for c in bpy.data.collections[names_.SURVEY].children if not c.hide_render] == [s.survey_pairs[2].name]
    assert bpy.ops.uw_stereo.survey_full_surface() == {'FINISHED'}
    full = core("io.ply").read_ply(s.survey_pairs[2].left)[0]
    assert len(bpy.data.objects[s.survey_pairs[2].name].data.vertices) == len(full) > 100


def test_a_survey_sets_model_loads_in_the_z_up_world(addon, tmp_path):
    """A survey with "model" (and refined surfaces): the specimen set's 4 pairs in one model; Load
    Survey shows each pair's sigmas on its decimated surface and brings the set's fused mesh in as
    one object of "UW Survey Models", unparented, its vertices at their Z-up world coordinates:
    mapped back through world_from_rig into the reference pair's frame they lie on the renders'
    true plate (under 1 mm median), and the plate is ahead (+Y)."""
    folder = tmp_path / "survey"
    folder.mkdir()
    (folder / "specimens").symlink_to(SAMPLE / "specimens")
    StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"]).save_json(folder / "rig.json")
    (folder / "survey.json").write_text(json.dumps({"kind": "uw_stereo.survey", "rig": "rig.json",
                                                    "sets": ["specimens"], "range_m": [0.5, 1.5], "model": True,
                                                    "refine_surfaces": True}))
    s = bpy.context.scene.uw_stereo
    s.survey_folder, s.survey_out, s.survey_workers = str(folder), str(tmp_path / "out"), 2
    assert bpy.ops.uw_stereo.survey() == {'FINISHED'}
    summary = bpy.data.texts[extension("names").SURVEY_TEXT].as_string()
    assert "model of set specimens: 4 of 4 pairs registered" in summary
    s.survey_preview_points = 500
    assert bpy.ops.uw_stereo.load_survey() == {'FINISHED'}
    names_ = extension("names")
    pair = bpy.data.objects[s.survey_pairs[0].name]  # a refined pair's decimated surface shows its sigmas
    sigma_mm = np.array([d.value for d in pair.data.attributes["sigma_mm"].data])
    assert np.isfinite(sigma_mm).mean() > 0.8 and 0.005 < np.nanmedian(sigma_mm) < 0.3
    obj = bpy.data.objects[names_.survey_model("specimens")]
    assert obj.parent is None and [c.name for c in obj.users_collection] == [names_.SURVEY_MODELS]
    assert obj["uw_stereo_surface"].endswith("fused_mesh.ply")
    world = np.array([tuple(obj.matrix_world @ v.co) for v in obj.data.vertices])
    assert 500 < len(world) <= 20 * 500
    model = json.loads((tmp_path / "out" / "model" / "specimens" / "model.json").read_text())
    gt = json.loads((SAMPLE / "specimens" / "ground_truth.json").read_text())
    ref = next(i for i in gt["images"] if i["name"].startswith(model["reference_pair"]))
    R, t = np.array(ref["left_from_target"]["R"]), np.array(ref["left_from_target"]["t_m"])
    P = (world @ core("geometry.world").world_from_rig()[:3, :3] - t) @ R
    on = (P[:, 0] > 0.01) & (P[:, 0] < 0.39) & (P[:, 1] > 0.01) & (P[:, 1] < 0.29)
    plate = core("imaging.specimens").Specimens()
    assert on.mean() > 0.5 and np.median(np.abs(P[on, 2] - plate.height(P[on, 0], P[on, 1]))) < 1e-3
    assert np.median(world[:, 1]) > 0.5
