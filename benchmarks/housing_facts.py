"""Can board views determine a housing's glass thickness or a dome's radius? The precision the
exact model allows, at the truth, with each fact fixed (as the calibration keeps them) or free.

For one camera of the example flat port (thick_far) and of the example dome: VIEWS board poses
(9x6 chessboard, 40 mm squares, 1-2.5 m, tilted up to 40 deg), each pose free (6 parameters), the
port's own parameters free (a flat port's tilt tangents and distance; a dome's centre), the
intrinsics known. The covariance is sigma^2 (J^T J)^-1 at the truth with 0.1 px per coordinate,
J by central differences of RefractiveCamera.project: no calibration code is involved, only the
model, so it says what ANY calibration from these views could reach.

    python benchmarks/housing_facts.py

Writes benchmarks/results/housing_facts.{md,json} and its section of docs/accuracy.md.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402

from uw_stereo_addon.geometry.examples import example_rig  # noqa: E402
from uw_stereo_addon.geometry.poses import rotation_from_axis_angle  # noqa: E402
from uw_stereo_addon.geometry.refractive import RefractiveCamera  # noqa: E402
from uw_stereo_addon.imaging.targets import parse_target  # noqa: E402

VIEWS = 12
PIXEL_SIGMA = 0.1
FACTS = {"flat": ("glass_thickness_m",), "dome": ("glass_thickness_m", "inner_radius_m")}


def poses(rng, n: int) -> np.ndarray:
    """(n, 6): rotation vector (rad) and translation (m) of the board in the camera frame."""
    out = []
    for _ in range(n):
        axis = rng.normal(size=3)
        axis[2] *= 0.2
        angle = np.radians(rng.uniform(10.0, 40.0))
        depth = rng.uniform(1.0, 2.5)
        out.append([*(axis / np.linalg.norm(axis) * angle), rng.uniform(-0.3, 0.3) * depth, rng.uniform(-0.2, 0.2) * depth,
                    depth])
    return np.array(out)


def covariance(cam: RefractiveCamera, board: np.ndarray, pose0: np.ndarray, facts: tuple) -> tuple[list, np.ndarray]:
    """(names of the housing parameters, their covariance) with the poses free."""
    port = cam.port
    names = list(port.FREE) + list(facts)
    x0 = np.concatenate([port.free_values(), [getattr(port, f) for f in facts], pose0.ravel()])
    k = len(names)
    centred = board - board.mean(axis=0)

    def pixels(x):
        p = port.with_free(x[:len(port.FREE)])
        p = dataclasses.replace(p, **dict(zip(facts, x[len(port.FREE):k])))
        camera = RefractiveCamera(pinhole=cam.pinhole, port=p)
        q = x[k:].reshape(-1, 6)
        X = np.concatenate([centred @ rotation_from_axis_angle(v[:3]).T + v[3:] for v in q])
        return camera.project(X).pixels.ravel()

    steps = 1e-6 * (1.0 + np.abs(x0))
    J = np.column_stack([(pixels(x0 + np.eye(len(x0))[j] * steps[j]) - pixels(x0 - np.eye(len(x0))[j] * steps[j]))
                         / (2 * steps[j]) for j in range(len(x0))])
    if not np.all(np.isfinite(J)):
        raise RuntimeError("a board point left the field of view: change the seed")
    C = PIXEL_SIGMA ** 2 * np.linalg.pinv(J.T @ J)
    return names, C[:k, :k]


def main():
    board = parse_target("chessboard:9x6:40").points
    rng = np.random.default_rng(4)
    rows = []
    for housing in ("thick_far", "dome"):
        cam = example_rig(housing).left
        pose0 = poses(rng, VIEWS)
        for facts in ((), FACTS[cam.port.kind]):
            names, C = covariance(cam, board, pose0, facts)
            sigma = np.sqrt(np.diag(C))
            corr = C / np.outer(sigma, sigma)
            rows.append({"housing": housing, "facts_free": list(facts),
                         "sigma": {n: float(s) for n, s in zip(names, sigma)},
                         "largest_correlation": {f: float(np.max(np.abs(np.delete(corr[names.index(f)],
                                                                                  names.index(f)))))
                                                 for f in facts}})
    lines = ["| housing | free besides the port's own parameters | sigma of each housing parameter (mm; tangents x 1000) "
             "| largest correlation of a free fact |", "|---|---|---|---:|"]
    for r in rows:
        text = ", ".join(f"{n} {s * 1e3:.3g}" for n, s in r["sigma"].items())
        corr = ", ".join(f"{f} {c:.4f}" for f, c in r["largest_correlation"].items()) or "-"
        lines.append(f"| {r['housing']} | {', '.join(r['facts_free']) or 'nothing (the facts known)'} | {text} "
                     f"| {corr} |")
    table = "\n".join(lines)
    md = (f"{table}\n\nOne camera, {VIEWS} board poses at 1-2.5 m, {PIXEL_SIGMA} px per coordinate, the "
          f"intrinsics known; measured by `python benchmarks/housing_facts.py`.\n")
    publish("housing_facts", md, {"rows": rows, "views": VIEWS, "pixel_sigma": PIXEL_SIGMA})
    print(table)


if __name__ == "__main__":
    main()
