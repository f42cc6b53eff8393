"""Target points detected in a stereo image set, arranged as calibration views.

- a *mono view* is one image of one camera: every target point that camera detected;
- a *stereo view* is one pair: only the points detected in BOTH images, in the same order;
- an image with fewer than :data:`MIN_VIEW_POINTS` points gives no view (its status is kept).

Pixels are OpenCV's ((0, 0) is the centre of the top-left pixel); object points are the target's
``points`` (metres, target frame) picked by the detected ids.

Large images are detected on a copy whose long side is ``max_detect_px`` (the detectors slow down
a lot with image size and gain nothing from pixels finer than the corner blur), and the points
are then refined at full resolution with ``cv2.cornerSubPix`` (chessboards, ChArUco, two-plane
targets); circle centres are scaled back unrefined (a blob centroid survives area downsampling).

Chessboard order: ``findChessboardCornersSB`` fixes a board's 180 deg ambiguity from its colours
when one of cols, rows is even and the other odd (our 9x6 boards): in our tests it returns the
corners last to first relative to ``Chessboard.points`` at every rotation of the board in the
image, i.e. the board turned 180 deg about its centre, which a calibration does not mind as long
as both images of a pair agree. To make sure they do, :meth:`DetectionResult.from_detections`
reverses the right corners where the first-to-last corner vector points the opposite way from
the left image's. This assumes both cameras are mounted the same way up (roll difference under
90 deg), as in every stereo housing we know of.
"""

from __future__ import annotations

import multiprocessing
import sys
from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError, UWStereoError
from ..imaging.detection import Detection, detect
from ..imaging.imagesets import ImageSetError, StereoSet, load_grey
from ..imaging.targets import Chessboard, CircleGrid

#: Fewest points an image needs to count as a view (a homography needs 4, with 2 to spare).
MIN_VIEW_POINTS = 6

_REFINE_CRITERIA = (3, 100, 1e-4)  # cv2.TERM_CRITERIA_EPS | COUNT: 100 iterations or 1e-4 px


@dataclass(frozen=True, kw_only=True)
class ImageStatus:
    """What the detector found in one image: ``status`` is 'found' (every target point),
    'partial' (some) or 'not found'; ``n_points`` how many; ``side`` 'left' or 'right';
    ``name`` the pair key."""

    name: str
    side: str
    status: str
    n_points: int


@dataclass(frozen=True, kw_only=True, eq=False)
class MonoView:
    """One image of one camera: ``ids`` (N,) into the target's points, ``object_points`` (N, 3) m
    in the target frame, ``pixels`` (N, 2) px."""

    name: str
    ids: np.ndarray
    object_points: np.ndarray
    pixels: np.ndarray

    def __post_init__(self):
        _check_view(self, {"pixels": self.pixels})


@dataclass(frozen=True, kw_only=True, eq=False)
class StereoView:
    """One stereo pair, the points detected in both images: ``ids`` (N,), ``object_points``
    (N, 3) m in the target frame, ``left`` and ``right`` (N, 2) px."""

    name: str
    ids: np.ndarray
    object_points: np.ndarray
    left: np.ndarray
    right: np.ndarray

    def __post_init__(self):
        _check_view(self, {"left": self.left, "right": self.right})


@dataclass(frozen=True, kw_only=True, eq=False)
class DetectionResult:
    """The views of a stereo set (only images with at least :data:`MIN_VIEW_POINTS` points, in the
    set's order) and the status of every image (left then right of each pair).

    :param image_size: (width, height) px of every image.
    """

    target: object
    image_size: tuple[int, int]
    stereo_views: tuple[StereoView, ...]
    left_views: tuple[MonoView, ...]
    right_views: tuple[MonoView, ...]
    statuses: tuple[ImageStatus, ...]

    @classmethod
    def from_detections(cls, target, image_size, names, left, right) -> "DetectionResult":
        """Views from one :class:`~uw_stereo_addon.detection.Detection` per left and per right
        image (``names`` the pair keys, all three in the same order), with the chessboard order
        check of the module docstring."""
        if not len(names) == len(left) == len(right):
            raise ShapeError(f"from_detections: {len(names)} names, {len(left)} left and {len(right)} right "
                             f"detections; expected one of each per pair")
        points = np.asarray(target.points, dtype=float)
        stereo, mono_l, mono_r, statuses = [], [], [], []
        for name, dl, dr in zip(names, left, right):
            if isinstance(target, Chessboard) and len(dl.ids) == len(dr.ids) == len(points):
                if (dl.pixels[-1] - dl.pixels[0]) @ (dr.pixels[-1] - dr.pixels[0]) < 0:
                    dr = Detection(dr.pixels[::-1].copy(), dr.ids)
            for side, d, views in (("left", dl, mono_l), ("right", dr, mono_r)):
                n = len(d.ids)
                status = "found" if n == len(points) else "partial" if n else "not found"
                statuses.append(ImageStatus(name=name, side=side, status=status, n_points=n))
                if n >= MIN_VIEW_POINTS:
                    views.append(MonoView(name=name, ids=d.ids, object_points=points[d.ids], pixels=d.pixels))
            ids, il, ir = np.intersect1d(dl.ids, dr.ids, return_indices=True)
            if len(ids) >= MIN_VIEW_POINTS:
                stereo.append(StereoView(name=name, ids=ids, object_points=points[ids],
                                         left=dl.pixels[il], right=dr.pixels[ir]))
        return cls(target=target, image_size=tuple(image_size), stereo_views=tuple(stereo),
                   left_views=tuple(mono_l), right_views=tuple(mono_r), statuses=tuple(statuses))


def detect_set(stereo_set: StereoSet, target, *, max_detect_px: int = 2000, processes: int = 2) -> DetectionResult:
    """Detect ``target`` in every image of ``stereo_set`` (see the module docstring).

    :param max_detect_px: images with a longer side are detected on a copy of this long side,
        then refined at full resolution.
    :param processes: worker processes (spawned, so safe inside Blender and on every platform;
        OpenCV runs single-threaded in each); 1 detects in this process. As with any spawned
        pool, a script calling this needs the ``if __name__ == "__main__":`` guard.
    """
    if int(max_detect_px) < 100:
        raise UWStereoError(f"max_detect_px: expected at least 100 px, got {max_detect_px}")
    if int(processes) < 1:
        raise UWStereoError(f"processes: expected 1 or more, got {processes}")
    jobs = [(path, target, int(max_detect_px), stereo_set.image_size)
            for path in stereo_set.left_paths + stereo_set.right_paths]
    if processes == 1 or len(jobs) == 1:
        found = [_detect_file(job) for job in jobs]
    else:
        with multiprocessing.get_context("spawn").Pool(min(processes, len(jobs)), _single_threaded_cv2) as pool:
            found = pool.map(_detect_file, jobs, chunksize=1)
    n = len(stereo_set)
    return DetectionResult.from_detections(target, stereo_set.image_size, stereo_set.names, found[:n], found[n:])


def detect_image(image: np.ndarray, target, *, max_detect_px: int = 2000) -> Detection:
    """Detect ``target`` in a grey image (H, W) uint8, on a copy whose long side is
    ``max_detect_px`` if the image is larger, with the points scaled back and refined at full
    resolution (see the module docstring)."""
    import cv2

    h, w = image.shape
    if max(w, h) <= max_detect_px:
        return detect(image, target)
    small_size = np.array([round(w * max_detect_px / max(w, h)), round(h * max_detect_px / max(w, h))])
    found = detect(cv2.resize(image, tuple(int(v) for v in small_size), interpolation=cv2.INTER_AREA), target)
    if not found.found:
        return found
    scale = small_size / (w, h)  # per axis: the sizes were rounded
    pixels = (found.pixels + 0.5) / scale - 0.5  # OpenCV pixel centres: edges scale, centres do not
    if isinstance(target, CircleGrid) or len(pixels) < 2:
        return Detection(pixels, found.ids)
    # half the window: 0.4 of the closest spacing of two points, so no window holds two corners
    gaps = np.linalg.norm(pixels[:, None] - pixels[None], axis=-1)
    half = int(np.clip(0.4 * gaps[np.triu_indices(len(pixels), 1)].min(), 2, 30))
    refined = cv2.cornerSubPix(image, pixels.astype(np.float32).reshape(-1, 1, 2), (half, half), (-1, -1),
                               _REFINE_CRITERIA).reshape(-1, 2).astype(float)
    keep = np.linalg.norm(refined - pixels, axis=-1) <= half  # a corner that ran off is dropped
    return Detection(refined[keep], found.ids[keep])


# ---------------------------------------------------------------------- helpers
def _check_view(view, pixel_arrays: dict) -> None:
    ids = np.asarray(view.ids, dtype=int).ravel()
    object_points = np.asarray(view.object_points, dtype=float)
    if object_points.shape != (len(ids), 3):
        raise ShapeError(f"{view.name}: object_points: expected shape ({len(ids)}, 3), got {object_points.shape}")
    object.__setattr__(view, "ids", ids)
    object.__setattr__(view, "object_points", object_points)
    for field_name, value in pixel_arrays.items():
        pixels = np.asarray(value, dtype=float)
        if pixels.shape != (len(ids), 2):
            raise ShapeError(f"{view.name}: {field_name}: expected shape ({len(ids)}, 2), got {pixels.shape}")
        object.__setattr__(view, field_name, pixels)


def _single_threaded_cv2() -> None:
    """A detection worker's set-up: OpenCV on one thread, and Ctrl-C left to the parent process,
    which stops the pool (a worker interrupted on its own prints tracebacks, and the pool restarts it)."""
    import signal

    import cv2

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    if sys.platform.startswith("linux"):  # parent SIGKILLed: die with it, not print BrokenPipeError tracebacks
        try:
            import ctypes

            ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _detect_file(job) -> Detection:
    path, target, max_detect_px, image_size = job
    image = load_grey(path)
    if image.shape[::-1] != tuple(image_size):
        raise ImageSetError(f"{path}: decodes to {image.shape[1]}x{image.shape[0]} px, but its header and the "
                            f"rest of the set say {image_size[0]}x{image_size[1]} px; replace the file")
    return detect_image(image, target, max_detect_px=max_detect_px)
