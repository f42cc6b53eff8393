"""docs/accuracy.md is written by the benchmarks: each one rewrites its own section there.

A benchmark that has written benchmarks/results/<name>.md calls ``write_section(name, text)`` with the
same text; its section of docs/accuracy.md, between ``<!-- begin <name> -->`` and ``<!-- end <name> -->``,
becomes the section's heading and set-up (SECTIONS below), a stamp with the date and the commit
(``git rev-parse --short HEAD``, "+dirty" when tracked files other than the benchmarks' own outputs
have uncommitted changes), and that text. The rest of the document is left as it is; a missing
document is started from HEADER. Written atomically (a temporary file renamed over the old one).

    python benchmarks/accuracy_doc.py --from-results [NAME ...]

rewrites the sections from the existing benchmarks/results/<name>.md without running anything, each
stamped with the date and commit that recorded that file (or the current ones when the file has
uncommitted changes).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "accuracy.md"
RESULTS = REPO / "benchmarks" / "results"

#: name -> (heading, set-up: what was rendered and compared; no figures, those come from the run).
SECTIONS = {
    "projection_throughput": (
        "Forward projection: speed and exactness",
        ("`RefractiveCamera.project` against the brute-force Fermat (least optical path) reference, "
         "measured in the same run on one thread: by default 1e6 random points in the field of view of each "
         "camera at 0.3-15 m (fewer for the reference): the sample rig's two flat ports, the example dome and "
         "the example tank wall shared by both cameras. The error is the worst round trip "
         "`|project(backproject(px)) - px|`.")),
    "triangulation_speed": (
        "Triangulation: speed and honest covariance",
        ("100 000 exact refractive pixel pairs of the `thick_far` rig, one thread: the midpoint of the "
         "exact rays, and the full `triangulate` (midpoint, one Gauss-Newton step on the exact "
         "reprojection error, per-point covariance), against OpenCV's linear pinhole triangulation "
         "(`cv2.triangulatePoints`, wrong underwater) of the same pairs in the same run; then the "
         "standardised error of the refined points on pixels with noise.")),
    "model_adjustment": (
        "Multi-pair models: COLMAP's poses and the exact adjustment",
        ("Each example housing's textured surface rendered by Cycles in 8 poses at 1.2-2.5 m, at 800x600 and "
         "at the rigs' own 1600x1200 (the same poses), the multi-pair model (`sfm`) made with the renders' true "
         "rig: COLMAP on the rectified views, then the exact adjustment of all poses and points against the "
         "original pixels through the housings, on COLMAP's keypoints and again on the pixels refined "
         "photometrically (tracks.py; at 1600x1200 this default only). Each pair's pose against the renders' "
         "truth (relative to the reference pair: the translation of left_from_reference, the camera centre, and "
         "the camera centre after the best rigid fit of all centres to the true ones), its 1-sigma from the "
         "adjustment (on refined pixels widened per pair by tracks.shared_pixel_factors) and the error over it (1 if "
         "sigmas are honest), and the points against the known surface.")),
    "adjustment_scaling": (
        "Survey-sized models: the exact adjustment's time and memory",
        ("A simulated transect of P pairs of the thick far port's rig at 800x600 over an undulating seabed "
         "(1.6-2.0 m altitude, a pair every 0.25 m, each point seen by about 4 pairs), exact projections with "
         "0.05 px noise (the refined pixels' level), the adjustment started 5 mm and 0.1 deg off: its time and "
         "peak numpy memory against P, all in the same run, and the worst pair against the truth. The same "
         "adjustment started at the truth gives the optimum that the noise allows (a chain of pairs without a "
         "loop drifts): how far the fit stopped from it, in its 1-sigmas, and its errors over its 1-sigmas.")),
    "survey_model": (
        "A rendered survey of 300 pairs, end to end, with its model",
        ("The thick far port's rig at 800x600 (Cycles, 4 samples) looking at the textured surface from 300 poses at "
         "1.2-2.5 m: one `survey` command with `\"model\": true` on 2 local workers (every pair's fast-path surface, "
         "then the set's model: COLMAP with sequential matching, the exact adjustment on refined pixels, the merged "
         "and fused surfaces); each pair's pose against the renders' truth (the reference pair held at it, and after "
         "the best rigid fit of all camera centres; the translation's error over its 1-sigma) and the points, the "
         "merged surfaces and the fused mesh against the true surface.")),
    "survey_throughput": (
        "Surveys on Dask: throughput",
        ("A survey of the sample's 10 rendered 800x600 pairs linked under new names (the same work per pair "
         "as a real survey: this measures throughput, not accuracy), run by `run_survey` on a local "
         "dask.distributed cluster of 1 and of 2 single-threaded worker processes, in the same run; the peak "
         "memory of a worker process; and one pair's survey work against a bare cv2 SGBM of the same rectified "
         "pair.")),
    "dome_real": (
        "Real dome port: one camera in air (dome on) and underwater",
        ("The real `uw_dome_port_sixer51` set (../shared/data, its SOURCE.md): 22 in-air and 25 underwater "
         "1440x1080 images of an 8x6-corner 30 mm chessboard, through a dome of radii 43.552 / 47.302 mm "
         "(n_glass 1.495, n_water 1.333, the owner's values). Zhang in air, then the dome's decentring (its "
         "centre in the camera frame) by the exact refractive adjustment, single-camera mode; the same "
         "jointly with the intrinsics, the in-air views modelled through the dome in air. RMS per point "
         "(2-D); the held-out RMS fits only each board's pose.")),
    "dome_accuracy": (
        "Dome ports: calibration and the 500 mm bar at 1600x1200",
        ("The example dome rig (50 mm acrylic domes, 7 mm thick, decentred (+-1.5, -1.0, -5.0) mm) rendered by "
         "Cycles at 1600x1200: 30 in-air board pairs at 0.5-1.2 m with the domes on, 10 underwater at 1-2.5 m, "
         "8 pairs of a 500 mm bar at 0.8-3.5 m. Calibrated jointly, the in-air views through the domes in air "
         "or the domes ignored in air; the decentrings against the truth, the bar from its ends' exact "
         "projections and from refined clicks 1 px off, against the pinhole baseline (a) and the true rig.")),
    "thick_far_accuracy": (
        "The far flat port, in-air images with the housings on, at 1600x1200",
        ("The example thick_far rig (20 mm glass 70 mm from the lens, both cameras) rendered by Cycles at "
         "1600x1200: 30 in-air board pairs at 0.5-1.2 m taken with the housings on (air outside the ports), "
         "10 underwater at 1-2.5 m, 8 pairs of a 500 mm bar at 0.8-3.5 m. Calibrated jointly, the in-air views "
         "through the housings in air or the housings ignored in air; the port distances and tilts against "
         "the truth, the bar from its ends' exact projections and from refined clicks 1 px off, against the "
         "pinhole baseline (a) and the true rig.")),
    "housing_facts": (
        "Why the glass thickness and a dome's radius are known facts, not estimated",
        ("The precision any calibration from board views could reach, from the exact model alone: one camera "
         "of the example far flat port and of the example dome, 12 board poses at 1-2.5 m (each free), the "
         "port's own parameters free, 0.1 px per coordinate, the intrinsics known; the covariance at the truth "
         "with the glass thickness (and a dome's radius) fixed, as the calibration keeps them, or free.")),
    "air_housings": (
        "In-air calibration images with the housings on",
        ("The two sample projects (800x600 Cycles renders with truth): the flat ports' underwater boards and "
         "500 mm bars with an in-air board set rendered through the same ports with air outside (the sample's "
         "own in-air poses; its own in-air set, without housings, is the control), and the dome sample as it is "
         "(its in-air images are taken through the domes). Each calibrated jointly with the in-air views "
         "modelled through the housings in air, and as if taken without housings. The bar from its ends' exact "
         "projections (the calibration's error alone) and from refined clicks 1 px off.")),
    "pixel_oracle": (
        "Per-pixel oracle: the virtual rig against the exact model at every pixel",
        ("A plane that emits its own coordinates as colour, rendered by Cycles through each example "
         "housing (one sample per pixel through a Gaussian pixel filter 0.01 px wide, float EXR, no view "
         "transform), so that every pixel tells where the ray through its centre lands; those points "
         "projected with `RefractiveCamera.project` and compared with the pixels (operators/pixel_oracle.py). "
         "No feature detection: the floor is Cycles' float arithmetic. Then each housing built wrong in "
         "Blender, rendered and compared with the true model: what the oracle sees of a construction error. "
         "The test suite runs the same at 800x600 (tests/blender/test_pixel_oracle.py: RMS <= 0.002 px, "
         "99.9th percentile <= 0.001 px, no crack through a flat port, at most 5e-4 of a dome's pixels; "
         "every housing built wrong above 0.01 px RMS).")),
    "render_oracle": (
        "Render-and-detect oracle",
        ("A 9x6 chessboard (40 mm squares) rendered by Cycles through each example housing at 1-2.5 m, "
         "detected with `cv2.findChessboardCornersSB` and compared with `RefractiveCamera.project` of the "
         "true corners. This pins the pixel centres, the y flip, sensor fit, shift, pixel aspect and the "
         "port construction of the virtual rig; the test suite runs the same at 800x600 "
         "(tests/blender/test_oracle.py: RMS <= 0.1 px, max <= 0.3 px). Render time per pair, absolute "
         "and against the camera in air in the same run (on a busy 2-core machine: take the ratios as "
         "rough).")),
    "calibration_accuracy": (
        "Calibration accuracy",
        ("1600x1200 renders of `thin_close` and `thick_far`: 40 in-air board pairs at 0.5-1.2 m, 15 "
         "underwater board pairs at 1-2.5 m, 8 pairs of a textured surface for baseline (c), then a "
         "500 mm scale bar at 0.8-3.5 m (so the range extrapolates, as in the field). The bar's ends "
         "are triangulated with each calibration from their exact projections (the calibration's error "
         "alone) and from clicks 1 px off refined onto their saddle points (detection noise added). "
         "Compared: the joint refractive adjustment (default), the two-step one (in-air calibration "
         "kept fixed underwater), baselines (a), (b) and (c), and the true rig (what locating the bar "
         "ends costs). The second table: each port's distance d and tilt against the truth, with "
         "their sigmas (also with the true intrinsics given); the third: reprojection RMS, adjustment "
         "time and views used. Plot: "
         "[benchmarks/results/calibration_accuracy.png](../benchmarks/results/calibration_accuracy.png).")),
    "correction": (
        "Correction and rectification",
        ("Chessboards rendered at 1600x1200 through `thin_close` and `thick_far` over 0.5-4 m (40 mm "
         "squares from 1.9 m, 20 mm squares at 0.5-1.5 m); their corners detected in the ORIGINAL images "
         "and mapped exactly into the rectified ones. The figure is the vertical disparity "
         "`|y_left - y_right|` of each corner pair, for the correction with the best-fit virtual centre "
         "(default), with the camera centre (the reference-distance correction of [1], "
         "[references.md](references.md)), and "
         "for the in-air pinhole model used unchanged; \"exact corners\" uses the corners' exact "
         "projections instead of the detections (the model's share alone). The renders' true rig is "
         "used, so the figure is the correction's, not the calibration's. The second table: building "
         "the maps and remapping for a 20 MP camera, against a bare `cv2.remap` in the same run.")),
    "measurement": (
        "Measurement: lengths and heights, and honest sigmas",
        ("With the joint calibrations of the calibration benchmark: the rendered 500 mm bar measured "
         "from clicked ends (1 px off, refined onto the targets' saddle points, as the main job's "
         "`corner` mode), with the click sigma of the refined ends and the calibration's covariance; "
         "and specimen heights on 1600x1200 renders of the specimen plate (cones 25 mm, domes "
         "25-40 mm; 10 poses at 0.6-1.5 m tilted up to 35 deg): each top and up to 8 plate points "
         "around it clicked with Gaussian noise, measured as clicked and with the plate's plane and "
         "the specimen's top fitted to both images (`refine_height`, the main job's `plane` and `top` "
         "modes). \"error / sigma spread\" is the spread of the standardised errors: 1 when the "
         "reported sigma is honest. \"fit offset\": how far the fitted points land from their true "
         "projections.")),
    "reconstruction": (
        "Dense surfaces and multi-pair models",
        ("Renders with known surfaces: the sample project's specimen plate (800x600, 0.8-0.9 m, true "
         "rig) and the calibration benchmark's textured surface sets (1600x1200, 1.2-2.5 m, an analytic "
         "height field; with the true rig, and with the joint calibration, what a user gets, where "
         "`calibration_accuracy.py` ran in the same `--work`). Each set twice: the matcher alone "
         "(rectified for the set's 1-3 m, a survey's fast path) and refined (what `run` and "
         "`reconstruct` do: rectified for the pair's own range, every point refined in the original "
         "images). Error along the surface normal; per pair its own offset and the spread around it "
         "(median absolute deviation); sigma honesty: the spread of error / sigma (1.4826 x its "
         "MAD; 1 is honest; the sigma scale was tuned on the sample plate, the first refined row); "
         "rows apart: how far the true surface's points lie from the same row in the two rectified "
         "images (median per pair); time of a pair against a bare `cv2.StereoSGBM` on the same "
         "rectified pair, in the same run. The "
         "second table: all pairs of a set in one COLMAP model (`sfm`), its points against the surface "
         "in the reference pair's frame (so the other pairs' pose errors count) and how far each "
         "pair's position lands from the truth. The third: on the specimen plates (the sample's, and "
         "1600x1200 renders at 1.2-1.5 m where `calibration_accuracy.py` rendered them), how far the "
         "surface lies above each specimen's top (the median over the points within 3 mm of the apex "
         "of the true surface's height minus theirs; negative: rounded off), the median over the pairs "
         "per specimen and the worst pair.")),
    "plan_accuracy": (
        "Precision planner: predictions against renders, and its speed",
        ("The planner's length sigma (`planning.precision.length_sigma`, pixel share) at the true ends of "
         "30 rendered 500 mm bars per housing (`thin_close`, `thick_far`; 800x600 Cycles renders at "
         "0.8-3.5 m), against the errors of the same bars measured from refined (saddle-point) ends "
         "with the TRUE rig, so only the end localisation errs. The click sigma is tuned on one "
         "housing's set (RMS offset of the refined ends from their exact projections) and the "
         "prediction is reported on the other. Then the time of the `plan` command and of "
         "`predict_volume` on a 50x50x50 grid, against `triangulate` of as many exact pixel pairs in "
         "the same run.")),
    "calibration_plan": (
        "Calibration planner: predicted parameter sigmas against repeated calibrations",
        ("For a planned calibration (boards, views, ranges, tilts), the parameter sigmas predicted by "
         "`planning.calibration_plan` against the scatter of repeated calibrations of simulated "
         "views with independent pixel noise (Monte Carlo).")),
}

HEADER = """\
# Accuracy and speed

**Where the figures come from.** Every figure in this document is measured by a script in
`benchmarks/` on **Cycles renders with known scene truth**: stereo sets rendered by Blender's Cycles
through the exact virtual housings (scripts/render_stereo_set.py), with every camera, port, target
point, pose and surface known, so each error is against the truth, not against another method. No
figure here comes from real photographs: the real datasets in `../shared/data` (never copied into the
repository; tests find them through `UWSTEREO_REAL_DATA`, which `scripts/test.sh` sets) are used by
the tests (at present OpenCV's in-air stereo sample: our in-air calibration equals OpenCV's,
tests/core/test_air_calibration.py). The main job's table (README) is the sample project's, also
rendered.

**How this document is written.** Each section between `<!-- begin NAME -->` and `<!-- end NAME -->`
is rewritten by `python benchmarks/NAME.py` when it finishes (with the same text as
benchmarks/results/NAME.md), stamped with the date and the commit it ran at ("+dirty": with
uncommitted changes). Do not edit those sections by hand; the text outside them is hand-written.
`python benchmarks/accuracy_doc.py --from-results` rewrites them from benchmarks/results/*.md
without running anything (stamped with the commit that recorded each file). The benchmarks take
minutes to hours on 2 cores; how to read their figures is in the user guide
([user-guide.md](user-guide.md), section 10).

**Housings** (uw_stereo_addon/geometry/examples.py): two 1600x1200 cameras 250 mm apart, converging
by 3 deg, mild barrel distortion, sea water (15 degC, 35 psu, 550 nm), behind

- `thin_close`: a 5 mm acrylic port 10 mm from the lens (nearly a single viewpoint);
- `thick_far`: a 30 mm glass port 80 mm from the lens, tilted 3 deg;
- `tilted`: a 15 mm glass port 40 mm from the lens, tilted 5 deg;
- `air`: no housing.

**Calibrations compared** (the baselines keep their letters everywhere: README, reports, tables):

- *refractive joint* (the default): the exact refractive model, one bundle adjustment over the in-air
  and underwater images of both housings, the intrinsics, the stereo pose and every board pose;
- *refractive two-step*: the same model with the in-air calibration kept fixed underwater;
- **baseline (a)**, *pinhole underwater*: the usual workaround, a pinhole camera with distortion
  fitted to the underwater images, so that focal length and distortion absorb the refraction (right
  only near the distances of the boards: a flat port is not a single-viewpoint camera);
- **baseline (b)**, *in air unchanged*: the in-air calibration used underwater as it is;
- **baseline (c)**, *self-calibration*: no board underwater, pycolmap structure from motion on a
  textured scene (one SIMPLE_RADIAL camera per side) scaled by the measured baseline;
- *true rig*: the renders' own rig, the floor of what the measurement can do.

**Running them** (from the checkout, with `.venv/bin/python`; DIR holds the renders and is reused):

```bash
python benchmarks/projection_throughput.py                   # seconds
python benchmarks/triangulation_speed.py                     # seconds
python benchmarks/render_oracle.py                           # Cycles renders, minutes
python benchmarks/pixel_oracle.py                            # Cycles renders, minutes
python benchmarks/calibration_accuracy.py --work DIR --render  # renders the boards, bar, surface and specimen sets
python benchmarks/correction.py --work DIR --render          # renders its own board sets
python benchmarks/measurement.py --work DIR                  # after calibration_accuracy (its rigs and renders)
python benchmarks/reconstruction.py --work DIR               # after calibration_accuracy (its surface sets)
python benchmarks/housing_accuracy.py --housing dome --work DIR       # renders its sets at 1600x1200, about an hour
python benchmarks/housing_accuracy.py --housing thick_far --work DIR  # the same for the far flat port
python benchmarks/housing_facts.py                           # seconds, no renders
```

## Exactness of the camera model

Asserted by tests/core/test_refractive.py on every run of the tests (not a benchmark):

| check | result |
|---|---|
| `project(backproject(px)) - px`, whole image every 20 px, depths 0.2-20 m, d 0-150 mm, t 0-30 mm, tilt <= 5 deg | < 1e-6 px asserted; ~1e-12 px measured |
| against an independent Fermat (least optical path) solver on random points | < 1e-6 px asserted; ~1e-12 px measured |
| Snell's law n1 sin a1 = n2 sin a2 at both interfaces | < 1e-12 |
| undistortion vs distortion (exact inverse, 8-coefficient model) | < 1e-12 in normalised coordinates (OpenCV's `undistortPoints` is off by > 1e-6 px in the corners) |
"""


def _git(*args: str) -> str | None:
    """Output of a git command in the repository, None when git or the checkout is missing."""
    try:
        done = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=30,
                              check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


# The benchmarks' own outputs: changes there do not make a run "+dirty".
_OUTPUTS = (":(exclude)benchmarks/results", ":(exclude)docs/accuracy.md")


def current_stamp() -> tuple[str, str]:
    """(today's date, short commit of HEAD with "+dirty" when tracked files have uncommitted changes)."""
    commit = _git("rev-parse", "--short", "HEAD") or "unknown commit"
    changes = _git("status", "--porcelain", "--untracked-files=no", "--", ".", *_OUTPUTS)
    if changes:
        commit += "+dirty"
    return datetime.date.today().isoformat(), commit


def recorded_stamp(path: Path) -> tuple[str, str]:
    """(date, commit) of the commit that last recorded ``path``; the current stamp when it has
    uncommitted changes or was never committed."""
    rel = path.resolve().relative_to(REPO).as_posix()
    if _git("status", "--porcelain", "--", rel) == "":
        line = _git("log", "-1", "--format=%cs %h", "--", rel)
        if line:
            date, commit = line.split()
            return date, commit
    return current_stamp()


def markers(name: str) -> tuple[str, str]:
    return f"<!-- begin {name} -->", f"<!-- end {name} -->"


#: the command of a benchmark whose name is not its script's
COMMANDS = {"dome_accuracy": "benchmarks/housing_accuracy.py --housing dome",
            "thick_far_accuracy": "benchmarks/housing_accuracy.py --housing thick_far"}


def section(name: str, text: str, stamp: tuple[str, str]) -> str:
    """The whole section of ``name``, markers included."""
    if name not in SECTIONS:
        raise KeyError(f"no section {name!r} in benchmarks/accuracy_doc.py; add it to SECTIONS")
    title, setup = SECTIONS[name]
    begin, end = markers(name)
    date, commit = stamp
    setup = textwrap.fill(setup, width=100, break_long_words=False, break_on_hyphens=False)
    return (f"{begin}\n## {title}\n\n{setup}\n\n"
            f"_Written by `python {COMMANDS.get(name, f'benchmarks/{name}.py')}` on {date} at commit {commit}._\n\n"
            f"{text.strip()}\n{end}\n")


def replace_section(doc: str, name: str, block: str) -> str:
    """``doc`` with the section of ``name`` replaced by ``block`` (inserted in SECTIONS order when absent)."""
    begin, end = markers(name)
    found = re.search(re.escape(begin) + r".*?" + re.escape(end) + r"\n?", doc, flags=re.DOTALL)
    if found:
        return doc[:found.start()] + block + doc[found.end():]
    order = list(SECTIONS)
    for later in order[order.index(name) + 1:]:
        at = doc.find(markers(later)[0])
        if at >= 0:
            return doc[:at] + block + "\n" + doc[at:]
    return doc.rstrip("\n") + "\n\n" + block


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder, renamed over it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_sections(texts: dict[str, str], stamps: dict[str, tuple[str, str]] | None = None,
                   doc_path: Path = DOC) -> Path:
    """Rewrite the sections named in ``texts`` (name -> the benchmark's markdown) in one write."""
    doc = doc_path.read_text(encoding="utf-8") if doc_path.exists() else HEADER
    for name, text in texts.items():
        stamp = (stamps or {}).get(name) or current_stamp()
        doc = replace_section(doc, name, section(name, text, stamp))
    write_atomic(doc_path, doc)
    return doc_path


def write_section(name: str, text: str, doc_path: Path = DOC) -> Path:
    """Rewrite the section of benchmark ``name`` with the markdown of benchmarks/results/<name>.md."""
    return write_sections({name: text}, doc_path=doc_path)


def publish(name: str, md: str, data=None) -> Path:
    """What benchmark ``name`` measured: benchmarks/results/<name>.md (and <name>.json with ``data``,
    when given), written atomically, and its section of docs/accuracy.md; returns the results folder."""
    if data is not None:
        write_atomic(RESULTS / f"{name}.json", json.dumps(data, indent=1) + "\n")
    write_atomic(RESULTS / f"{name}.md", md)
    write_section(name, md)
    return RESULTS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--from-results", action="store_true", required=True,
                        help="rewrite the sections from benchmarks/results/<name>.md (nothing is run)")
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"sections to rewrite (default: all of {', '.join(SECTIONS)})")
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in SECTIONS]
    if unknown:
        parser.error(f"unknown section {unknown[0]!r}; choose from {', '.join(SECTIONS)}")
    texts, stamps = {}, {}
    for name in args.names or list(SECTIONS):
        path = RESULTS / f"{name}.md"
        if not path.exists():
            print(f"skipped {name}: no {path.relative_to(REPO)}", file=sys.stderr)
            continue
        texts[name] = path.read_text(encoding="utf-8")
        stamps[name] = recorded_stamp(path)
    out = write_sections(texts, stamps)
    print(f"wrote {out.relative_to(REPO)}: {', '.join(f'{n} ({stamps[n][1]})' for n in texts)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
