"""Real dome-port data: one camera in a dome housing, a chessboard in air (dome on) and underwater.

    python benchmarks/dome_real.py [--data $UWSTEREO_REAL_DATA]

The set (``uw_dome_port_sixer51``, see its SOURCE.md; never copied into the repo): 22 in-air and 25
underwater 1440x1080 images of an 8x6-corner, 30 mm chessboard; dome inner/outer radius 43.552 /
47.302 mm, n_glass 1.495, n_water 1.333 (the owner's values). Steps, as a dome user calibrates:

1. Zhang in air (the dome on: a centred dome in air bends nothing, a decentred one a little);
2. the dome's decentring (3 parameters) from the underwater views with those intrinsics fixed
   (two-step), and jointly with the intrinsics, the in-air views modelled through the dome in air;
3. the underwater RMS against the in-air one (close if the model explains the refraction), against
   a pinhole fitted underwater (OpenCV, 9 free intrinsics) and against the in-air pinhole used
   underwater unchanged;
4. cross-check: calibrate on the even underwater images, predict the odd ones' corners with only
   each board's pose free (:func:`held_out_rms`), for the refractive model and for the pinhole fitted
   underwater on the same even images.

Writes benchmarks/results/dome_real.{md,json} and its section of docs/accuracy.md.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402

from uw_stereo_addon.calibration.air import calibrate_camera  # noqa: E402
from uw_stereo_addon.calibration.refractive import HousingFacts  # noqa: E402
from uw_stereo_addon.calibration.single import calibrate_single, detect_views, held_out_rms  # noqa: E402
from uw_stereo_addon.geometry.refractive import RefractiveCamera  # noqa: E402
from uw_stereo_addon.imaging.targets import parse_target  # noqa: E402

SET = "uw_dome_port_sixer51"
TARGET = "chessboard:8x6:30"
#: The owner's housing (calibration_dome_optimization.py): radii 43.552 / 47.302 mm, indices.
FACTS = HousingFacts(glass_thickness_m=0.047302 - 0.043552, n_glass=1.495, n_water=1.333,
                     dome_inner_radius_m=0.043552)
#: The owner's estimate of the offset between camera centre and dome centre (m), from a log cut short.
OWNER_OFFSET_M = (0.0, 0.00008, -0.0072)


def views(root: Path):
    """(in-air views, underwater views, image size) of the set, detected."""
    target = parse_target(TARGET)
    air, size = detect_views(sorted((root / SET / "air").glob("*.png")), target)
    water, _ = detect_views(sorted((root / SET / "underwater").glob("*.png")), target)
    return air, water, size, target


def pinhole_underwater(water_views, size):
    """OpenCV's pinhole (5 coefficients) fitted to underwater views: the refraction absorbed."""
    return calibrate_camera(water_views, size, 0.0, 5, 0, "underwater pinhole")


def run(root: Path) -> dict:
    air, water, size, target = views(root)
    two_step = calibrate_single(air, water, size, target, FACTS, air_housings=True)
    joint = calibrate_single(air, water, size, target, FACTS, air_housings=True, joint=True)
    pin_uw = pinhole_underwater(water, size)
    bare = held_out_rms(two_step.air_camera, water)[0]  # the in-air pinhole used underwater, poses refitted
    even, odd = water[0::2], water[1::2]
    half = calibrate_single(air, even, size, target, FACTS, air_housings=True)
    pin_half = pinhole_underwater(even, size)
    out = {"views": {"air": len(air), "underwater": len(water)}, "air_rms_px": two_step.air_rms_px,
           "pinhole_underwater_rms_px": pin_uw.rms_px, "in_air_pinhole_underwater_rms_px": bare,
           "owner_offset_m": OWNER_OFFSET_M}
    for name, cal in (("two_step", two_step), ("joint", joint)):
        p = cal.refractive.parameters
        out[name] = {"rms_px": cal.refractive.rms_px,
                     "centre_m": [p[f"left.centre_{a}_m"][0] for a in "xyz"],
                     "centre_sigma_m": [p[f"left.centre_{a}_m"][1] for a in "xyz"]}
    out["cross_check"] = {
        "refractive_fit_rms_px": half.refractive.rms_px,
        "refractive_held_out_rms_px": held_out_rms(half.camera, odd)[0],
        "pinhole_fit_rms_px": pin_half.rms_px,
        "pinhole_held_out_rms_px": held_out_rms(RefractiveCamera(pinhole=pin_half.camera), odd)[0]}
    return out


def table(r: dict) -> str:
    def mm(v, s=None):
        text = ", ".join(f"{x * 1e3:+.2f}" for x in v)
        return f"({text})" + (" +- (" + ", ".join(f"{x * 1e3:.2f}" for x in s) + ")" if s else "")

    c = r["cross_check"]
    lines = ["| model | underwater RMS (px) | dome centre in the camera frame (mm), 1 sigma |", "|---|---:|---|",
             f"| in-air pinhole (Zhang, {r['views']['air']} in-air views) | {r['air_rms_px']:.3f} (in air) | |",
             f"| two-step: in-air intrinsics fixed, decentring from {r['views']['underwater']} underwater views "
             f"| {r['two_step']['rms_px']:.3f} | {mm(r['two_step']['centre_m'], r['two_step']['centre_sigma_m'])} |",
             f"| joint: intrinsics and decentring, in-air views through the dome in air | {r['joint']['rms_px']:.3f} "
             f"| {mm(r['joint']['centre_m'], r['joint']['centre_sigma_m'])} |",
             f"| pinhole fitted underwater (OpenCV, refraction absorbed) | {r['pinhole_underwater_rms_px']:.3f} | |",
             f"| in-air pinhole used underwater unchanged (board poses refitted) "
             f"| {r['in_air_pinhole_underwater_rms_px']:.3f} | |",
             f"| the owner's estimate (a log cut short; sign convention not stated) | | {mm(r['owner_offset_m'])} |",
             "", "Cross-check: calibrated on the 13 even underwater images, the 12 odd ones predicted with only "
             "each board's pose free:", "",
             "| model | RMS on its own images (px) | RMS on the held-out images (px) |", "|---|---:|---:|",
             f"| refractive dome (two-step) | {c['refractive_fit_rms_px']:.3f} | {c['refractive_held_out_rms_px']:.3f} |",
             f"| pinhole fitted underwater | {c['pinhole_fit_rms_px']:.3f} | {c['pinhole_held_out_rms_px']:.3f} |"]
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", default=os.environ.get("UWSTEREO_REAL_DATA", str(REPO.parent / "shared" / "data")))
    args = parser.parse_args()
    result = run(Path(args.data))
    text = table(result)
    publish("dome_real", text + "\n\nMeasured by `python benchmarks/dome_real.py`.\n", result)
    print(text)


if __name__ == "__main__":
    main()
