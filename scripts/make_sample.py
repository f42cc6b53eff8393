"""Regenerate the images, clicks and ground truth of a sample project (sample_projects/*/).

The project's rig (its make_rig.py, saved as rig.json) at half size (800x600) photographs, through
Cycles renders:

- air/: a chessboard of 10x7 squares of 60 mm (9x6 inner corners) in air: the same cameras
  without housings, or with the housings in air when project.json says "air_housings": true; 0.7-1.6 m;
- water/: the same board underwater, 0.6-3.0 m;
- bar/: a 500 mm scale bar (two 2x2-checker targets), 0.8-3.0 m;
- specimens/: the specimen plate of O'Byrne et al. 2016 (cones and domes on a textured plate), 0.5-0.9 m.

clicks.csv holds what a user would click for the measurements: both ends of the bar in every bar
pair (refined onto the targets' checker corners by the main job), and per specimen its apex plus
up to eight points on the plate around it. Each click is drawn around its exact projection with a
careful user's noise (``--click-sigma`` px); the right clicks the main job refines get twice that.
The plate points and the tops are refined by fitting the plate's plane and the specimen to both
images (refine 'plane' and 'top': photometric.refine_height). truth.json holds the true lengths and heights and the rendered rig,
which only the main job's error columns read.

    .venv/bin/python scripts/make_sample.py sample_projects/flat_port_pair [--samples 16] [--clicks-only] [--only SET ...]

Renders take about 8 min on two cores (flat ports; about 15 for the dome sample, whose caps are
finely meshed); the images are stored as 8-bit grey PNGs (about 3 MB).
"""

import argparse
import csv
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from uw_stereo_addon.geometry.poses import Pose  # noqa: E402
from uw_stereo_addon.geometry.rig import StereoRig  # noqa: E402
from uw_stereo_addon.imaging.specimens import Specimens  # noqa: E402

SCALE = 0.5
SETS = {  # folder: (in water, target, poses, near m, far m, max tilt deg, seed)
    "air": (False, "chessboard:9x6:60", 20, 0.7, 1.6, 40, 1),
    "water": (True, "chessboard:9x6:60", 16, 0.6, 3.0, 40, 2),
    "bar": (True, "scalebar:500", 6, 0.8, 3.0, 30, 3),
    "specimens": (True, "specimens", 4, 0.5, 0.9, 30, 4),
}
#: plate points (target frame, m) clicked around each specimen for its base plane
BASE_RING_M = 0.020  # beyond the specimen's base radius (Specimens.base_ring)


def make_rig(project: Path) -> StereoRig:
    """The rig of the project's own make_rig.py."""
    spec = importlib.util.spec_from_file_location(f"make_rig_{project.name}", project / "make_rig.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.make_rig()


def render(project: Path, samples: int, work: Path, only=None) -> None:
    import cv2

    rig = make_rig(project).scaled(SCALE)
    settings = json.loads((project / "project.json").read_text())
    with_housings = settings.get("air_housings", False)
    air = rig.in_air(with_housings, f"{project.name} in air" + (" (housings on)" if with_housings else ""))
    work.mkdir(parents=True, exist_ok=True)
    rig.save_json(work / "water_rig.json", overwrite=True)
    air.save_json(work / "air_rig.json", overwrite=True)
    for name, (water, target, poses, near, far, tilt, seed) in SETS.items():
        if only and name not in only:
            continue
        out = project / name
        if out.exists():
            shutil.rmtree(out)
        subprocess.run([sys.executable, str(REPO / "scripts" / "render_stereo_set.py"),
                        "--rig", str(work / ("water_rig.json" if water else "air_rig.json")),
                        "--target", target, "--poses", str(poses), "--near", str(near), "--far", str(far),
                        "--max-tilt", str(tilt), "--seed", str(seed), "--samples", str(samples),
                        "--out", str(out)], check=True, capture_output=True)
        (out / "rig_rendered.json").unlink()  # the rig is in ground_truth.json
        for png in sorted(out.glob("*/*.png")):  # grey, as the detections read them: a third of the size
            cv2.imwrite(str(png), cv2.imread(str(png), cv2.IMREAD_GRAYSCALE), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(f"rendered {out}")


def _project(rig: StereoRig, pose: Pose, points_target: np.ndarray):
    X = pose.apply(points_target)
    return rig.left.project(X).pixels, rig.right.project(rig.right_from_left(X)).pixels


def write_clicks(project: Path, click_sigma: float, seed: int = 5) -> None:
    """clicks.csv (set, pair, measurement, kind, point, refine, x_left, y_left, x_right, y_right; px;
    docs/file-formats.md) and truth.json (true values by measurement, and the rendered rig)."""
    rng = np.random.default_rng(seed)
    rows, truth = [], {}

    def add(stereo_set, pair, measurement, kind, point, refine, pl, pr):
        pl = pl + rng.normal(0.0, click_sigma, 2)
        pr = pr + rng.normal(0.0, 2 * click_sigma if refine != "none" else click_sigma, 2)
        rows.append([stereo_set, pair, f"{measurement} ({Path(pair).stem})", kind, point, refine,
                     *(f"{v:.2f}" for v in (*pl, *pr))])

    bar = json.loads((project / "bar" / "ground_truth.json").read_text())
    for image in bar["images"]:
        for k, end in enumerate("ab"):
            add("bar", image["name"], "bar", "length", end, "corner", np.array(image["pixels_left"][k]),
                np.array(image["pixels_right"][k]))
        truth[f"bar ({Path(image['name']).stem})"] = {"kind": "length", "value_mm": bar["target"]["length_m"] * 1e3}

    gt = json.loads((project / "specimens" / "ground_truth.json").read_text())
    rig, plate = StereoRig.from_dict(gt["rig"]), Specimens()
    items = [("cone", c) for c in plate.cones] + [("dome", d) for d in plate.domes]
    for image in gt["images"]:
        pose = Pose(R=np.array(image["left_from_target"]["R"]), t=np.array(image["left_from_target"]["t_m"]))
        for k, (kind, (x, y, height, radius)) in enumerate(items):
            name = f"{kind} {k + 1}"
            ring = plate.base_ring(k, BASE_RING_M)
            pts = np.vstack([[[x, y, -height]], ring])
            pl, pr = _project(rig, pose, pts)
            if not (np.all(np.isfinite(pl)) and np.all(np.isfinite(pr))):
                continue
            for j in range(len(pts)):
                # the top and the base plane are fitted to both images (photometric.refine_height)
                refine = "top" if j == 0 else "plane"
                add("specimens", image["name"], name, "height", "apex" if j == 0 else f"base {j}", refine,
                    pl[j], pr[j])
            truth[f"{name} ({Path(image['name']).stem})"] = {"kind": "height", "value_mm": height * 1e3}
    with open(project / "clicks.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["set", "pair", "measurement", "kind", "point", "refine", "x_left", "y_left", "x_right", "y_right"])
        w.writerows(rows)
    (project / "truth.json").write_text(json.dumps({"note": "true values of the sample's measurements (renders)",
                                                 "measurements": truth, "rig": gt["rig"]}, indent=1) + "\n")
    print(f"wrote {project / 'clicks.csv'} ({len(rows)} clicks) and {project / 'truth.json'}")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("project", type=Path, help="the sample project's folder (holding project.json and make_rig.py)")
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--click-sigma", type=float, default=0.3,
                   help="click noise, px (right clicks that are refined: twice that)")
    p.add_argument("--clicks-only", action="store_true", help="keep the images, redraw the clicks")
    p.add_argument("--only", nargs="+", choices=list(SETS), help="render only these sets")
    p.add_argument("--work", default="/tmp/uw_sample_rigs", help="folder for the rigs handed to the renderer")
    args = p.parse_args()
    project = args.project.resolve()
    make_rig(project).save_json(project / "rig.json", overwrite=True)
    if not args.clicks_only:
        render(project, args.samples, Path(args.work), args.only)
    write_clicks(project, args.click_sigma)


if __name__ == "__main__":
    main()
