"""Real data (issue 14, item 5): refractive triangulation through a water-filled glass box, scored
against the known 3-D positions of a printed target -- truth the product did not compute.

The dataset (``$UWSTEREO_REAL_DATA/refractive_glass_tank_3dtarget``, never copied into the repo;
its SOURCE.md says where it comes from). World frame, millimetres in the files: the corner of a
three-plane chessboard target (squares 18.7 mm; the back wall X = 0, the side wall Y = 0, the floor
Z = 0). A phone camera at two poses ("view1", "view2") photographs the target in air
(``viewN.jpg``) and again with a water-filled glass box (150 x 200 x 150 mm, X x Y x Z, 3 mm glass)
standing on the floor against the back wall (``viewN_refractive.jpg``). The owner gives a 9-point DLT
calibration (K, R, T) of each in-air image, fitted to the clicked points [A] of correspondences.txt,
and 27 hand-clicked, integer-pixel correspondences [B] of the back-wall corners (0, 18.7 j, 18.7 i) mm
seen through the box in the refractive images. Images 3648 x 2736, no distortion model.

Which face is which. The cameras are in air on the +X side (centres at X = 469 and 327 mm). The light
from a back-wall corner crosses the box's water and leaves it through the face towards the cameras:
water | glass from X = 147 to 150 mm | air. So each camera's flat port is the world plane X = 150 mm
(the air-glass surface, the port's inner surface), normal (-1, 0, 0) from the camera into the water,
glass 3 mm, indices 1.0 / 1.49 / 1.33 (the owner's). In the camera frames that interface is 319 and
177 mm away and tilted 17.8 and 25.0 degrees. The box's far wall (glass from X = 0 to 3 mm, against
the target) is not modelled: the model's water reaches the target. That moves a ray's end by
3 mm x |tan(a_water) - tan(a_glass)| < 0.16 mm at these angles (up to 23 degrees in the water), under
10 % of the errors measured here.

The owner's cameras, converted to the core's conventions (metres, OpenCV camera frames, proper
rotations): the DLT determines P = K [R | T] only up to scale, and the owner's decomposition returns
R with det -1. View 1: every point has a negative depth, i.e. the owner's P is -1 times a proper
camera, so R, T -> -R, -T (K unchanged). View 2: K has fy < 0; with F = diag(1, -1, 1),
K [R | T] = (K F) [F R | F T], so K -> K F (fy > 0, skew sign flipped) and R, T -> F R, F T: the
camera's y axis flipped to point down the image, as OpenCV's does. Neither step changes P (up to
its scale), so pixels are untouched; ``test_owner_cameras_convert_to_opencv_frames`` checks both by
reprojecting the owner's calibration points.

What limits these tests: the owner's DLT is good to ~5 px at best. Fitted to only 9 points, it
reprojects them to 1-4 px but the other target corners by 7-11 px RMS per sheet (up to 16 px at
the 27 back-wall corners), and even a free 11-parameter DLT fitted to all 163 corners of view 1's
three sheets leaves 5.8 px RMS (hand-placed paper sheets that are not exactly on the nominal grid,
an uncalibrated phone lens). The [B] pixels are integer
clicks (within ~1-2 px of a sub-pixel corner). Between the in-air and the refractive shot the view-1
camera turned by ~0.8 degrees (its refractive image is shifted by ~(20, 43) px), so the owner's
calibration does not quite fit the refractive images. Hence the loose limits below (2x, 1.3x).

(a) ``test_refraction_beats_in_air_triangulation``: with the owner's calibration as given, exact
    refractive triangulation of [B] is at least 2x closer to the truth than pinhole triangulation.
(b) ``test_reposed_refraction_matches_in_air_control``: each refractive image's pose re-estimated
    from target corners seen in AIR in that image (on the back wall above the water surface, and on
    the side wall and floor in front of the box); the mean error must be within 1.3x of the in-air
    control (the same 27 corners, detected in the in-air images, triangulated with the owner's
    calibration). The dataset gives no pixels of such corners, so the test measures them itself:
    OpenCV ``cornerSubPix`` from the owner's predictions, kept only where 5 starts agree to 0.5 px and
    the spot is a chessboard X-junction. The pose is re-estimated as a correction of the owner's pose
    (6 degrees of freedom): the one whose PREDICTED image motion of those corners between the in-air
    and the refractive image matches their OBSERVED motion. A direct PnP on the nominal 3-D corner
    positions with the owner's K fixed does not work here: the 5-15 px disagreement of the owner's K
    and the sheets (see above) enters the pose (measured: 5.1 mm through the water, and 7.0 mm for
    the in-air images re-posed the same way); measuring the motion cancels it, as the same corners
    sit at nearly the same pixels in both images. Corners whose line of sight crosses the box
    face below its rim (Z < 150 mm) but above the water are seen through the 3 mm glass with air
    behind it, and are predicted exactly so (a port with n_water = 1.0, 1-4 px). View 1 finds 20 such
    corners in both images on all three sheets (its fitted change: a 0.84 degree turn, the centre
    moved < 1 mm); view 2 sees only the back wall's two rows (15 corners), so its change is less well
    determined: 0.3 px of noise added to the corners moves the (b) result between 1.75 and 2.3 mm.
Each check is also run on a deliberately broken model and must FAIL there (the mutation tests).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from uw_stereo_addon.geometry.camera import PinholeCamera
from uw_stereo_addon.geometry.interface import FlatInterface
from uw_stereo_addon.geometry.ports import flat_port_from_world_plane
from uw_stereo_addon.geometry.refractive import RefractiveCamera
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.reconstruction.triangulation import triangulate

cv2 = pytest.importorskip("cv2")

DATASET = "refractive_glass_tank_3dtarget"
SIZE = (3648, 2736)
SQUARE_M = 0.0187
FACE_X_M = 0.150          # the box face towards the cameras: air | glass X 147-150 mm | water
GLASS_M = 0.003
BOX_Y_M = 0.200           # the box's extent along Y (from the side wall) ...
BOX_TOP_M = 0.150         # ... and the height of its rim
NORMAL_WORLD = np.array([-1.0, 0.0, 0.0])   # from the cameras (X > 150 mm) into the water
N_GLASS, N_WATER = 1.49, 1.33
#: the axes spanned by each sheet: "X" is the back wall X = 0, "Y" the side wall, "Z" the floor
AXES = {"X": (1, 2), "Y": (0, 2), "Z": (0, 1)}
#: corners visible in air in the refractive images: the back wall's rows Z = 149.6 and 168.3 mm (above
#: the water surface), the side wall's and the floor's columns X = 168.3 mm (in front of the box face)
AIR_CORNERS = ([("X", a, b) for b in (8, 9) for a in range(1, 10)]
               + [("Y", 9, b) for b in range(1, 10)] + [("Z", 9, b) for b in range(1, 10)])


# ---------------------------------------------------------------------------------------- data
def corner_point(sheet: str, a: int, b: int) -> np.ndarray:
    """World position (m) of the chessboard corner with grid indices (a, b) on ``sheet``."""
    X = np.zeros(3)
    i, j = AXES[sheet]
    X[i], X[j] = a * SQUARE_M, b * SQUARE_M
    return X


def read_correspondences(path: Path):
    """[A] (N, 6): view, u, v, X, Y, Z mm and [B] (27, 6): i, j, u1, v1, u2, v2 of correspondences.txt."""
    section, rows = None, {"A": [], "B": []}
    for line in path.read_text().splitlines():
        if line.startswith(("# [A]", "# [B]")):
            section = line[3]
        elif line.strip() and not line.startswith("#"):
            rows[section].append([float(v) for v in line.split()])
    return np.array(rows["A"]), np.array(rows["B"])


def opencv_camera(K, R, T_mm, points_world_m):
    """The owner's DLT camera (K, R with det -1, T in mm) as (K, R, T_m) of a proper OpenCV camera
    with the same projection matrix up to scale (see the module docstring): R, T -> -R, -T when the
    ``points_world_m`` (all of them seen by the camera) have negative depths; then, when fy < 0,
    K -> K F, R -> F R, T -> F T with F = diag(1, -1, 1)."""
    K, R, T = np.array(K, dtype=float), np.array(R, dtype=float), np.array(T_mm, dtype=float) / 1000.0
    depth = points_world_m @ R[2] + T[2]
    if np.all(depth < 0):
        R, T = -R, -T
    if K[1, 1] < 0:
        F = np.diag([1.0, -1.0, 1.0])
        K, R, T = K @ F, F @ R, F @ T
    return K, R, T


def pinhole_px(K, R, T, X):
    """Pinhole projection (N, 2) of world points X (N, 3) m by X_cam = R X + T, pixels by K."""
    P = (X @ R.T + T) @ K.T
    return P[:, :2] / P[:, 2:]


def tank_port(R, T, *, n_glass=N_GLASS, n_water=N_WATER, shift_m=0.0):
    """The box face as the flat port of the camera with pose (R, T): the world plane X = 150 mm (moved
    ``shift_m`` away from the camera for the mutation), 3 mm glass."""
    port = flat_port_from_world_plane(R, T, NORMAL_WORLD, -FACE_X_M, GLASS_M, n_glass=n_glass, n_water=n_water)
    return dataclasses.replace(port, interface_distance_m=port.interface_distance_m + shift_m)


def stereo_rig(cams, ports) -> StereoRig:
    """Left = view 1, right = view 2; X_right = R X_left + T from the two world poses."""
    (K1, R1, T1), (K2, R2, T2) = cams
    R = R2 @ R1.T
    return StereoRig(left=RefractiveCamera(pinhole=PinholeCamera(K=K1, image_size=SIZE), port=ports[0]),
                     right=RefractiveCamera(pinhole=PinholeCamera(K=K2, image_size=SIZE), port=ports[1]),
                     R=R, T=T2 - R @ T1)


def mean_error_mm(cams, ports, left_px, right_px, truth_m) -> float:
    """Mean 3-D distance (mm) of the exact triangulation of the pixel pairs from the truth (world)."""
    tri = triangulate(stereo_rig(cams, ports), left_px, right_px)
    assert tri.valid.all()
    _, R1, T1 = cams[0]
    world = (tri.points - T1) @ R1
    return float(np.linalg.norm(world - truth_m, axis=1).mean() * 1000.0)


# ---------------------------------------------------------------------------------------- corners
def _half_window(K, R, T, sheet, X) -> int:
    """cornerSubPix half window: 0.3 of the smaller projected side of a square at X, 5 to 45 px."""
    sides = []
    for k in AXES[sheet]:
        d = np.zeros(3)
        d[k] = SQUARE_M / 2
        p = pinhole_px(K, R, T, np.array([X - d, X + d]))
        sides.append(np.linalg.norm(p[1] - p[0]))
    return int(np.clip(0.3 * min(sides), 5, 45))


def find_corner(grey, smooth, guess, half):
    """The sub-pixel chessboard corner near ``guess`` (OpenCV pixels), or None: cornerSubPix (window
    ``half``, then a third of it) from the guess and 4 starts around it must agree to 0.5 px, and a
    circle around the result must cross exactly 4 black/white edges with some contrast."""
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-3)
    if not (2 * half < guess[0] < SIZE[0] - 2 * half and 2 * half < guess[1] < SIZE[1] - 2 * half):
        return None
    found = []
    for sx, sy in ((0, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)):
        c = np.array([[guess + np.array([sx, sy]) * half / 3]], dtype=np.float32)
        cv2.cornerSubPix(grey, c, (half, half), (-1, -1), criteria)
        cv2.cornerSubPix(grey, c, (max(4, half // 3),) * 2, (-1, -1), criteria)
        found.append(c.reshape(2).astype(float))
    found = np.array(found)
    if np.linalg.norm(found - found[0], axis=1).max() > 0.5:
        return None
    angle = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
    r = max(5.0, 0.6 * half)
    xs = (found[0, 0] + r * np.cos(angle)).astype(np.float32)[None]
    ys = (found[0, 1] + r * np.sin(angle)).astype(np.float32)[None]
    ring = cv2.remap(smooth, xs, ys, cv2.INTER_LINEAR)[0]
    sign = np.sign(ring - np.median(ring))
    if np.sum(sign != np.roll(sign, 1)) != 4 or np.percentile(ring, 90) - np.percentile(ring, 10) < 12:
        return None
    return found[0]


def find_corners(image, cam, corners, guesses):
    """{(sheet, a, b): pixel} of the ``corners`` found near their ``guesses`` (N, 2) in ``image``."""
    grey, smooth = image
    K, R, T = cam
    out = {}
    for key, guess in zip(corners, guesses):
        q = find_corner(grey, smooth, guess, _half_window(K, R, T, key[0], corner_point(*key)))
        if q is not None:
            out[key] = q
    return out


def image_shift(a, b, pixels) -> np.ndarray:
    """Translation (2,) px of image ``b`` against image ``a`` (phase correlation) around ``pixels``."""
    x0, y0 = np.maximum(pixels.min(axis=0) - 150, 0).astype(int)
    x1, y1 = np.minimum(pixels.max(axis=0) + 150, SIZE).astype(int)
    crops = [(im[y0:y1, x0:x1] - im[y0:y1, x0:x1].mean()) / im[y0:y1, x0:x1].std() for im in (a, b)]
    window = cv2.createHanningWindow(crops[0].shape[::-1], cv2.CV_32F)
    (dx, dy), _ = cv2.phaseCorrelate(crops[0], crops[1], window)
    return np.array([dx, dy])


# ---------------------------------------------------------------------------------------- poses
def _through_glass(C, X) -> np.ndarray:
    """(N,) True where the line of sight from C to X (N, 3) crosses the box face inside the glass pane
    above the water: behind the face plane, crossing it below the rim."""
    X = np.asarray(X)
    t = (FACE_X_M - C[0]) / (X[:, 0] - C[0])
    hit = C + t[:, None] * (X - C)
    return (X[:, 0] < FACE_X_M) & (hit[:, 1] > 0) & (hit[:, 1] < BOX_Y_M) & (hit[:, 2] < BOX_TOP_M)


def predicted_px(cam, X, through_glass, n_glass) -> np.ndarray:
    """Pixels (N, 2) of world points X seen in air, through the 3 mm glass (air behind it) where
    ``through_glass``: the exact refractive projection of a port with n_water = 1."""
    K, R, T = cam
    px = pinhole_px(K, R, T, X)
    if through_glass.any():
        pane = RefractiveCamera(pinhole=PinholeCamera(K=K, image_size=SIZE),
                                port=tank_port(R, T, n_glass=n_glass, n_water=1.0))
        px[through_glass] = pane.project((X @ R.T + T)[through_glass]).pixels
    return px


def repose(cam, X, q_air, q_ref, n_glass):
    """The owner's in-air camera ``cam`` re-posed for the refractive image: the 6-DoF pose change
    (rotation about, and move of, the centre of projection) whose predicted image motion of the world
    corners X (N, 3) m matches the observed motion q_ref - q_air (N, 2) px; corners whose residual
    exceeds max(3 x median, 3 px) are dropped (twice). Returns ((K, R, T), residuals px, kept mask)."""
    from scipy.optimize import least_squares

    K, R, T = cam
    C = -R.T @ T
    glass = _through_glass(C, X)
    base = pinhole_px(K, R, T, X)

    def moved(p):
        Rn = cv2.Rodrigues(p[:3])[0] @ R
        return K, Rn, -Rn @ (C + p[3:])

    def residuals(p, keep):
        return (q_air + predicted_px(moved(p), X, glass, n_glass) - base - q_ref)[keep]

    keep = np.ones(len(X), dtype=bool)
    p = np.zeros(6)
    for _ in range(3):
        p = least_squares(lambda p, keep=keep: residuals(p, keep).ravel(), p,
                          x_scale=np.r_[[0.01] * 3, [0.005] * 3]).x
        r = np.linalg.norm(residuals(p, slice(None)), axis=1)
        keep = r < max(3 * np.median(r), 3.0)
    return moved(p), r, keep


# ---------------------------------------------------------------------------------------- scene
@lru_cache(maxsize=2)
def scene(root: str) -> dict:
    """Everything the tests compare, computed once per data folder (a few seconds)."""
    folder = Path(root) / DATASET
    A, B = read_correspondences(folder / "correspondences.txt")
    target = A[:, 3:] / 1000.0
    raw = [(np.load(folder / f"K{v}.npy"), np.load(folder / f"R{v}.npy"), np.load(folder / f"T{v}.npy"))
           for v in (1, 2)]
    cams = [opencv_camera(*raw[v], target[A[:, 0] == v + 1]) for v in (0, 1)]
    truth = np.stack([np.zeros(len(B)), B[:, 1] * SQUARE_M, B[:, 0] * SQUARE_M], axis=1)
    clicked = (B[:, 2:4], B[:, 4:6])

    def load(name):
        grey = cv2.imread(str(folder / f"{name}.jpg"), cv2.IMREAD_GRAYSCALE)
        return grey, cv2.GaussianBlur(grey, (0, 0), 1.5).astype(np.float32)

    back_wall = [("X", int(j), int(i)) for i, j in B[:, :2]]
    control, reposed, fits = [], [], []
    for v, cam in enumerate(cams):
        air, ref = load(f"view{v + 1}"), load(f"view{v + 1}_refractive")
        # in-air control: the 27 [B] corners measured in the in-air image
        found = find_corners(air, cam, back_wall, pinhole_px(*cam, truth))
        control.append(np.array([found.get(k, (np.nan, np.nan)) for k in back_wall]))
        # the corners seen in air in BOTH images, and the pose change between the two images
        X_all = np.array([corner_point(*k) for k in AIR_CORNERS])
        in_air = find_corners(air, cam, AIR_CORNERS, pinhole_px(*cam, X_all))
        keys = list(in_air)
        q_air = np.array([in_air[k] for k in keys])
        X = np.array([corner_point(*k) for k in keys])
        rows = np.array([k[0] == "X" for k in keys])
        guess = q_air + image_shift(air[0].astype(np.float32), ref[0].astype(np.float32), q_air[rows])
        fit = {}
        for _ in range(2):  # the second pass looks again where the first pose puts the corners
            in_ref = find_corners(ref, cam, keys, guess)
            both = [i for i, k in enumerate(keys) if k in in_ref]
            q_ref = np.array([in_ref[keys[i]] for i in both])
            for n_glass in (N_GLASS, 1.0):  # the model, and its mutation (no glass, no water)
                fit[n_glass] = repose(cam, X[both], q_air[both], q_ref, n_glass)
            new_cam = fit[N_GLASS][0]
            glass = _through_glass(-cam[1].T @ cam[2], X)
            guess = q_air + predicted_px(new_cam, X, glass, N_GLASS) - pinhole_px(*cam, X)
        reposed.append({n: f[0] for n, f in fit.items()})
        fits.append(fit[N_GLASS][1:] + (len(keys),))
    return {"cams": cams, "raw": raw, "A": A, "truth": truth, "clicked": clicked, "control": control,
            "reposed": reposed, "fits": fits}


def check_a(s, *, n_glass=N_GLASS, n_water=N_WATER, shift_m=0.0):
    """(passes, refractive mm, pinhole mm) of check (a) with the owner's calibration as given."""
    cams = s["cams"]
    ports = [tank_port(R, T, n_glass=n_glass, n_water=n_water, shift_m=shift_m) for _, R, T in cams]
    refractive = mean_error_mm(cams, ports, *s["clicked"], s["truth"])
    naive = mean_error_mm(cams, (None, None), *s["clicked"], s["truth"])
    return refractive * 2.0 <= naive, refractive, naive


def check_b(s, *, n_glass=N_GLASS, n_water=N_WATER, shift_m=0.0):
    """(passes, refractive mm, in-air control mm) of check (b): re-posed cameras (the poses re-estimated
    with the model's own glass index) against the in-air control."""
    cams = [r[N_GLASS if n_glass == N_GLASS else 1.0] for r in s["reposed"]]
    ports = [tank_port(R, T, n_glass=n_glass, n_water=n_water, shift_m=shift_m) for _, R, T in cams]
    refractive = mean_error_mm(cams, ports, *s["clicked"], s["truth"])
    control = mean_error_mm(s["cams"], (None, None), *s["control"], s["truth"])
    return refractive <= 1.3 * control, refractive, control


@pytest.fixture
def tank(real_data):
    folder = real_data / DATASET
    if not folder.is_dir():
        pytest.skip(f"{folder} is missing")
    return scene(str(real_data))


# ---------------------------------------------------------------------------------------- tests
def test_owner_cameras_convert_to_opencv_frames(tank):
    """Proper rotations, positive focal lengths and depths; the same pixels as the owner's P for the
    owner's own calibration points (to 1e-6 px) and within the DLT's few pixels of the clicks; the box
    face as each camera's port at the distance and tilt the geometry implies."""
    A = tank["A"]
    for v, ((K, R, T), (K0, R0, T0)) in enumerate(zip(tank["cams"], tank["raw"])):
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9) and np.allclose(R @ R.T, np.eye(3), atol=1e-9)
        assert K[0, 0] > 0 and K[1, 1] > 0 and K[1, 0] == 0 and K[2, 2] == 1
        a = A[A[:, 0] == v + 1]
        X = a[:, 3:] / 1000.0
        assert np.all(X @ R[2] + T[2] > 0.1)
        P0 = (X * 1000.0) @ (K0 @ R0).T + K0 @ T0
        np.testing.assert_allclose(pinhole_px(K, R, T, X), P0[:, :2] / P0[:, 2:], atol=1e-6)
        assert np.abs(pinhole_px(K, R, T, X) - a[:, 1:3]).max() < 5.0
        port = tank_port(R, T)
        assert 0.170 < port.interface_distance_m < 0.330
        assert 17.0 < port.tilt_deg < 26.0
        # the centre of projection is on the air side of the face, at the port's distance from it
        assert (-R.T @ T)[0] - FACE_X_M == pytest.approx(port.interface_distance_m, abs=1e-12)


def test_refraction_beats_in_air_triangulation(tank):
    """(a) The owner's calibration as given: exact refraction >= 2x closer to the truth than pinhole."""
    passes, refractive, naive = check_a(tank)
    assert passes, f"refractive {refractive:.2f} mm vs in-air model {naive:.2f} mm"


@pytest.mark.parametrize("mutation", [{"n_glass": 1.0, "n_water": 1.0}, {"shift_m": -0.030}],
                         ids=["indices_1", "interface_30mm_near"])
def test_refraction_check_fails_on_a_broken_model(tank, mutation):
    """Check (a) FAILS when the model is broken: no refraction at all (every index 1.0: the pinhole
    result itself) or the interface 30 mm nearer the camera. (30 mm FARTHER passes (a): the owner's
    view-1 pose is off for the refractive image and a farther interface happens to offset it; (b),
    with re-estimated poses, catches that one.)"""
    passes, refractive, naive = check_a(tank, **mutation)
    assert not passes, f"broken model: refractive {refractive:.2f} mm vs in-air model {naive:.2f} mm"


def test_reposed_refraction_matches_in_air_control(tank):
    """(b) Poses re-estimated from corners seen in air: within 1.3x of the in-air control."""
    for (residual, keep, n), control in zip(tank["fits"], tank["control"]):
        assert keep.sum() >= 10 and keep.sum() >= 0.7 * n  # enough in-air corners found in both images
        assert np.sqrt(np.mean(residual[keep] ** 2)) < 3.0  # and their motion fits one pose change
        assert np.isfinite(control).all()  # all 27 control corners found in the in-air image
    passes, refractive, control = check_b(tank)
    assert passes, f"refractive {refractive:.2f} mm vs in-air control {control:.2f} mm"


@pytest.mark.parametrize("mutation", [{"n_glass": 1.0, "n_water": 1.0}, {"shift_m": 0.030},
                                      {"shift_m": -0.030}],
                         ids=["indices_1", "interface_30mm_far", "interface_30mm_near"])
def test_reposed_check_fails_on_a_broken_model(tank, mutation):
    """Check (b) FAILS when the model is broken: every index 1.0 (poses re-estimated without the glass
    too), or the interface 30 mm off either way."""
    passes, refractive, control = check_b(tank, **mutation)
    assert not passes, f"broken model: refractive {refractive:.2f} mm vs in-air control {control:.2f} mm"


def test_the_box_face_as_one_shared_interface(tank):
    """The tank wall given ONCE (issue 15: a FlatInterface in the view-1 frame, 3 parameters instead
    of a port per camera): the rig derives view 2's port from it, equal to the port built from the
    world plane for that camera (to 1e-12), and check (a) gives the same result through it."""
    (K1, R1, T1), (K2, R2, T2) = tank["cams"]
    left = tank_port(R1, T1)
    interface = FlatInterface(normal=left.normal, distance_m=left.interface_distance_m, glass_thickness_m=GLASS_M,
                              n_glass=N_GLASS, n_water=N_WATER)
    rig = StereoRig(left=RefractiveCamera(pinhole=PinholeCamera(K=K1, image_size=SIZE)),
                    right=RefractiveCamera(pinhole=PinholeCamera(K=K2, image_size=SIZE)),
                    R=R2 @ R1.T, T=T2 - R2 @ R1.T @ T1, interface=interface)
    right = tank_port(R2, T2)
    np.testing.assert_allclose(rig.right.port.normal, right.normal, atol=1e-12)
    assert rig.right.port.interface_distance_m == pytest.approx(right.interface_distance_m, abs=1e-12)
    tri = triangulate(rig, *tank["clicked"])
    world = (tri.points - T1) @ R1
    through_interface = float(np.linalg.norm(world - tank["truth"], axis=1).mean() * 1000.0)
    passes, per_camera, naive = check_a(tank)
    assert through_interface == pytest.approx(per_camera, abs=1e-6) and passes
