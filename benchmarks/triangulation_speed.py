"""Triangulation speed: 100k exact refractive pixel pairs, midpoint and refined (with covariance),
against OpenCV's linear pinhole triangulation (cv2.triangulatePoints) of the same count measured in
the same run, and the accuracy of the refined points on noisy pixels (standardised error spread).

    python benchmarks/triangulation_speed.py

Writes benchmarks/results/triangulation_speed.md.
"""

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402
from projection_throughput import best_time  # noqa: E402

from uw_stereo_addon.geometry.examples import example_rig  # noqa: E402
from uw_stereo_addon.reconstruction.triangulation import triangulate, triangulate_midpoint  # noqa: E402


def main():
    import cv2

    cv2.setNumThreads(1)
    rig = example_rig("thick_far")
    rng = np.random.default_rng(0)
    n = 100_000
    X = rng.uniform([-0.5, -0.4, 0.8], [0.5, 0.4, 4.0], (n, 3))
    pl, pr = rig.left.project(X).pixels, rig.right.project(rig.right_from_left(X)).pixels
    ok = np.all(np.isfinite(pl), 1) & np.all(np.isfinite(pr), 1)
    pl, pr, X = pl[ok], pr[ok], X[ok]
    sigma = 0.3
    nl, nr = pl + rng.normal(0, sigma, pl.shape), pr + rng.normal(0, sigma, pr.shape)
    P1 = rig.left.pinhole.K @ np.eye(3, 4)
    P2 = rig.right.pinhole.K @ np.column_stack([rig.R, rig.T])
    t_cv = best_time(lambda: cv2.triangulatePoints(P1, P2, nl.T.copy(), nr.T.copy()), 3)
    t_mid = best_time(lambda: triangulate_midpoint(rig, nl, nr), 3)
    t_ref = best_time(lambda: triangulate(rig, nl, nr, pixel_sigma=sigma), 3)
    tri = triangulate(rig, nl, nr, pixel_sigma=sigma)
    e = tri.points - X
    z = np.einsum("ni,nij,nj->n", e, np.linalg.inv(tri.covariance), e)
    lines = [f"| method ({len(X)} pairs, thick far port, one thread) | time (s) | vs cv2.triangulatePoints (pinhole) |",
             "|---|---:|---:|",
             f"| cv2.triangulatePoints, pinhole model (reference, wrong underwater) | {t_cv:.3f} | 1.0x |",
             f"| triangulate_midpoint, exact refractive rays | {t_mid:.3f} | {t_mid / t_cv:.1f}x |",
             f"| triangulate: midpoint + exact reprojection step + covariance | {t_ref:.3f} | {t_ref / t_cv:.1f}x |",
             "", f"Refined points on pixels with {sigma} px noise: standardised error spread sqrt(mean chi2 / 3) = "
             f"{np.sqrt(np.mean(z) / 3):.3f} (1 = honest covariance); exact pixels give the points back to "
             f"{np.max(np.abs(triangulate(rig, pl[:1000], pr[:1000]).points - X[:1000])):.1e} m."]
    text = "\n".join(lines)
    md = text + "\n\nMeasured by `python benchmarks/triangulation_speed.py` (numpy, one OpenCV thread).\n"
    publish("triangulation_speed", md)
    print(text)


if __name__ == "__main__":
    main()
