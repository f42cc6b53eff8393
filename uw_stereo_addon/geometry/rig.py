"""Stereo rig: two refractive cameras and the pose of the right camera relative to the left.

Convention (cv2.stereoCalibrate's): the left camera frame is the rig frame and a point X_left in it
has right-camera coordinates ``X_right = R @ X_left + T`` (T in metres). Each camera's housing port
(flat or dome) is in that camera's own frame; a flat interface shared by both cameras (a tank wall)
is given once in the rig frame (``interface``) and each camera's port is derived from it.

Files:

- JSON (``save_json`` / ``load_json``), ``schema_version`` 2 (``port.type`` flat | dome, a rig-level
  ``interface``); files of schema_version 1 (flat ports only) still load. Floats are written with
  ``repr`` precision so a save/load round trip is exact; every field is validated on load with an
  error naming it;
- OpenCV FileStorage YAML (``export_opencv_yaml``) of the pinhole parts (K1, D1, K2, D2, R, T,
  image sizes) that ``cv2.FileStorage`` reads back; the housings have no OpenCV counterpart and are
  written beside them as plain numbers and as refractive-COLMAP port strings (``FLATPORT`` /
  ``DOMEPORT`` and their 8 parameters, :func:`colmap_port`).

See docs/file-formats.md for the JSON layout.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HousingGeometryError, RigFileError, UWStereoError
from ..io.arrays import finite_number
from ..io.files import atomic_output_path, atomic_write_text
from .camera import PinholeCamera
from .dome import DomePort
from .interface import FlatInterface
from .ports import FlatPort
from .poses import check_rotation
from .refractive import RefractiveCamera

SCHEMA_VERSION = 2
#: Schema versions this version reads: 1 (flat ports only) and 2.
READABLE_VERSIONS = (1, 2)
FILE_KIND = "uw_stereo.rig"


@dataclass(frozen=True, kw_only=True, eq=False)
class StereoRig:
    """Two refractive cameras and ``X_right = R @ X_left + T`` (T in metres).

    With ``interface`` (a flat interface shared by both cameras, in the rig frame) each camera's
    port is derived from it and (R, T): any port the cameras come with is replaced."""

    left: RefractiveCamera
    right: RefractiveCamera
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    T: np.ndarray = field(default_factory=lambda: np.zeros(3))
    metadata: dict = field(default_factory=dict)
    interface: FlatInterface | None = None

    def __post_init__(self):
        object.__setattr__(self, "R", check_rotation(self.R))
        T = np.array(self.T, dtype=float).ravel()
        if T.shape != (3,) or not np.all(np.isfinite(T)):
            raise RigFileError(f"T: expected 3 finite numbers (metres), got {self.T!r}")
        T.setflags(write=False)
        object.__setattr__(self, "T", T)
        if self.interface is not None:
            for side, pose in (("left", (np.eye(3), np.zeros(3))), ("right", (self.R, T))):
                try:
                    port = self.interface.port_for(*pose)
                except HousingGeometryError:
                    raise RigFileError(f"interface: the {side} camera is not on the air side of the interface (its "
                                       f"distance_m and normal put the camera in the water)") from None
                object.__setattr__(self, side, RefractiveCamera(pinhole=getattr(self, side).pinhole, port=port))

    @property
    def baseline_m(self) -> float:
        """Distance between the two centres of projection, metres."""
        return float(np.linalg.norm(self.T))

    def right_from_left(self, points_left) -> np.ndarray:
        """Points (..., 3) in the left camera frame -> the right camera frame (metres)."""
        return np.asarray(points_left, dtype=float) @ self.R.T + self.T

    def left_from_right(self, points_right) -> np.ndarray:
        """Points (..., 3) in the right camera frame -> the left camera frame (metres)."""
        return (np.asarray(points_right, dtype=float) - self.T) @ self.R

    def scaled(self, factor: float) -> "StereoRig":
        """The same rig for images resized by ``factor`` (see :meth:`PinholeCamera.scaled`)."""
        return StereoRig(
            left=RefractiveCamera(pinhole=self.left.pinhole.scaled(factor), port=self.left.port),
            right=RefractiveCamera(pinhole=self.right.pinhole.scaled(factor), port=self.right.port),
            R=self.R, T=self.T, metadata=dict(self.metadata), interface=self.interface)

    def with_housings(self, change, name: str | None = None) -> "StereoRig":
        """The same rig with its shared interface, or else each camera's port, replaced by
        ``change(part)`` (a port or interface -> another, or None for none; a camera in air stays in
        air, and ports derived from an interface are derived again). ``name`` goes into the metadata."""
        shared = self.interface is not None

        def port(cam):
            return None if shared or cam.port is None else change(cam.port)

        return StereoRig(left=RefractiveCamera(pinhole=self.left.pinhole, port=port(self.left)),
                         right=RefractiveCamera(pinhole=self.right.pinhole, port=port(self.right)),
                         R=self.R, T=self.T, metadata={"name": name} if name else {},
                         interface=change(self.interface) if shared else None)

    def in_air(self, with_housings: bool = True, name: str | None = None) -> "StereoRig":
        """The same rig in air: its housings (or shared interface) with air outside (n_water 1.0), as
        for in-air calibration images taken with the housings on, or the bare cameras
        (``with_housings`` False). ``name`` goes into the metadata."""
        return self.with_housings((lambda part: dataclasses.replace(part, n_water=1.0)) if with_housings
                                  else (lambda part: None), name)

    def equals(self, other: "StereoRig") -> bool:
        """Exact equality of every parameter (metadata included)."""
        return (
            isinstance(other, StereoRig)
            and self.left.equals(other.left)
            and self.right.equals(other.right)
            and np.array_equal(self.R, other.R)
            and np.array_equal(self.T, other.T)
            and self.metadata == other.metadata
            and (self.interface.equals(other.interface) if self.interface is not None else other.interface is None)
        )

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        shared = self.interface is not None
        return {
            "schema_version": SCHEMA_VERSION,
            "kind": FILE_KIND,
            "units": {"length": "m", "pixels": "OpenCV, (0, 0) = centre of the top-left pixel"},
            "left": _camera_to_dict(self.left, with_port=not shared),
            "right": _camera_to_dict(self.right, with_port=not shared),
            "right_from_left": {"R": self.R.tolist(), "T_m": self.T.tolist()},
            "interface": self.interface.to_dict() if shared else None,
            "metadata": self.metadata,
        }

    @classmethod
    def from_dict(cls, data: Any) -> "StereoRig":
        if not isinstance(data, dict):
            raise RigFileError("rig: expected a JSON object at the top level")
        version = _get(data, "schema_version", "")
        if type(version) is not int or version not in READABLE_VERSIONS:
            raise RigFileError(
                f"schema_version: this version of uw-stereo reads rig files of schema_version "
                f"{' or '.join(map(str, READABLE_VERSIONS))}, the file has {version!r}"
            )
        kind = data.get("kind", FILE_KIND)
        if kind != FILE_KIND:
            raise RigFileError(f"kind: expected {FILE_KIND!r}, got {kind!r} (is this a rig file?)")
        pose = _get(data, "right_from_left", "")
        metadata = data.get("metadata", {})
        if not isinstance(metadata, dict):
            raise RigFileError("metadata: expected a JSON object")
        R = check_rotation(_matrix(_get(pose, "R", "right_from_left."), "right_from_left.R", (3, 3)),
                            "right_from_left.R")
        if version == 1 and data.get("interface") is not None:
            raise RigFileError("interface: rig files of schema_version 1 have no shared interface (write schema_version 2)")
        interface = _interface_from_dict(data.get("interface")) if version >= 2 else None
        left = _camera_from_dict(_get(data, "left", ""), "left", version, shared=interface is not None)
        right = _camera_from_dict(_get(data, "right", ""), "right", version, shared=interface is not None)
        T = _matrix(_get(pose, "T_m", "right_from_left."), "right_from_left.T_m", (3,))
        return cls(left=left, right=right, R=R, T=T, metadata=metadata, interface=interface)

    def save_json(self, path, *, overwrite: bool = False) -> Path:
        """Write the rig as JSON atomically; refuses to replace an existing file unless ``overwrite``."""
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        return atomic_write_text(path, text, overwrite=overwrite)

    @classmethod
    def load_json(cls, path) -> "StereoRig":
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise RigFileError(f"{path}: cannot read the rig file ({e.strerror or e})") from None
        except UnicodeDecodeError:
            raise RigFileError(f"{path}: not a text (UTF-8 JSON) file; is this a rig file?") from None
        try:
            data = json.loads(text, parse_constant=_reject_constant)
        except json.JSONDecodeError as e:
            raise RigFileError(f"{path}: not valid JSON ({e.msg} at line {e.lineno}, column {e.colno})") from None
        except ValueError as e:  # an integer of thousands of digits (Python's int_max_str_digits)
            raise RigFileError(f"{path}: not a rig file ({e})") from None
        except RecursionError:
            raise RigFileError(f"{path}: not a rig file (lists or objects nested too deeply)") from None
        try:
            return cls.from_dict(data)
        except UWStereoError as e:
            raise RigFileError(f"{path}: {e}") from None

    # ------------------------------------------------------------------ OpenCV YAML
    def export_opencv_yaml(self, path, *, overwrite: bool = False) -> Path:
        """Write the pinhole parts as an OpenCV FileStorage YAML (K1, D1, K2, D2, R, T in metres,
        image sizes), plus each housing port's numbers as ``port1_*`` / ``port2_*`` and its
        refractive-COLMAP string (``port1_colmap``, :func:`colmap_port`) for reference."""
        import cv2

        with atomic_output_path(path, overwrite=overwrite) as tmp:
            fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
            if not fs.isOpened():
                raise RigFileError(f"{path}: OpenCV cannot open it for writing")
            for i, cam in ((1, self.left), (2, self.right)):
                fs.write(f"K{i}", cam.pinhole.K)
                fs.write(f"D{i}", cam.pinhole.dist.reshape(1, -1))
                fs.write(f"image_size{i}", np.array(cam.image_size, dtype=np.int32).reshape(1, 2))
                if cam.port is not None:
                    for name, value in cam.port.to_dict().items():
                        fs.write(f"port{i}_{name}", np.reshape(value, (1, -1)) if isinstance(value, list) else value)
                    fs.write(f"port{i}_colmap", colmap_port(cam.port))
            fs.write("R", self.R)
            fs.write("T", self.T.reshape(3, 1))
            fs.release()
            _check_written_yaml(tmp, path)
        return Path(path)


def _check_written_yaml(tmp: Path, path) -> None:
    """cv2.FileStorage reports no write errors (a full disk leaves an empty file): read the file back
    before it replaces anything, and raise a RigFileError naming ``path`` when it is not complete."""
    import cv2

    fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_READ) if Path(tmp).stat().st_size > 0 else None
    complete = fs is not None and fs.isOpened() and fs.getNode("T").mat() is not None
    if fs is not None:
        fs.release()
    if not complete:
        raise RigFileError(f"{path}: OpenCV could not write it completely (is the disk full?); nothing was replaced")


def describe_camera(name: str, cam: RefractiveCamera) -> str:
    """One line for a user: image size, focal lengths and principal point (px), port (mm, deg)."""
    p = cam.pinhole
    text = (f"{name}: {p.image_size[0]}x{p.image_size[1]} px, fx={p.fx:.1f} fy={p.fy:.1f} "
            f"cx={p.cx:.1f} cy={p.cy:.1f} px")
    return text + (", in air (no housing)" if cam.port is None else f"; {cam.port.describe()}")


def colmap_port(port) -> str:
    """A housing port in the refractive-COLMAP convention: the model name and its 8 parameters,
    ``FLATPORT Nx Ny Nz int_dist int_thick na ng nw`` or ``DOMEPORT Cx Cy Cz int_radius int_thick na
    ng nw`` (metres, camera frame), numbers at full precision."""
    if port.kind == "dome":
        name, values = "DOMEPORT", [*port.centre_m, port.inner_radius_m]
    else:
        name, values = "FLATPORT", [*port.normal, port.interface_distance_m]
    values += [port.glass_thickness_m, port.n_air, port.n_glass, port.n_water]
    return " ".join([name] + [repr(float(v)) for v in values])


# ---------------------------------------------------------------------- (de)serialisation helpers
def _reject_constant(name):
    raise RigFileError(f"the file contains {name}; every number in a rig file must be finite")


def _get(obj: Any, key: str, prefix: str):
    if not isinstance(obj, dict):
        raise RigFileError(f"{prefix.rstrip('.') or 'rig'}: expected a JSON object")
    if key not in obj:
        raise RigFileError(f"{prefix}{key}: missing field")
    return obj[key]


def _matrix(value: Any, name: str, shape: tuple) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise RigFileError(f"{name}: expected numbers of shape {shape}, got {value!r}") from None
    except OverflowError:  # an integer beyond the float range, e.g. 1 followed by 400 zeros
        raise RigFileError(f"{name}: holds a number too large to be a float") from None
    if a.shape != shape:
        raise RigFileError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise RigFileError(f"{name}: contains NaN or infinite values")
    return a


def _number(value: Any, name: str) -> float:
    return finite_number(value, name, RigFileError)


def _camera_to_dict(cam: RefractiveCamera, with_port: bool = True) -> dict:
    return {
        "image_size_px": list(cam.image_size),
        "K": cam.pinhole.K.tolist(),
        "distortion": {"model": "opencv", "coefficients": cam.pinhole.dist.tolist()},
        "port": cam.port.to_dict() if with_port and cam.port is not None else None,
    }


#: Per port type: its class, and the fields of its file block that are 3-vectors (the rest are numbers).
_PORT_TYPES = {"flat": (FlatPort, ("normal",)), "dome": (DomePort, ("centre_m",))}


def _fields(block: Any, cls, vectors: tuple, at: str) -> dict:
    """The constructor arguments of ``cls`` from a file block, each validated with its name."""
    out = {}
    for key in cls.__dataclass_fields__:
        value = _get(block, key, f"{at}.")
        out[key] = _matrix(value, f"{at}.{key}", (3,)) if key in vectors else _number(value, f"{at}.{key}")
    return out


def _interface_from_dict(block: Any) -> FlatInterface | None:
    if block is None:
        return None
    kind = _get(block, "type", "interface.")
    if kind != "flat":
        raise RigFileError(f"interface.type: only 'flat' shared interfaces are supported, got {kind!r}")
    fields = _fields(block, FlatInterface, ("normal",), "interface")  # its errors name the field already
    try:
        return FlatInterface(**fields)
    except UWStereoError as e:
        raise RigFileError(f"interface.{e}") from None


def _camera_from_dict(d: Any, name: str, version: int = SCHEMA_VERSION, shared: bool = False) -> RefractiveCamera:
    size = _get(d, "image_size_px", f"{name}.")
    if not (isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                               and v > 0 for v in size)):
        raise RigFileError(f"{name}.image_size_px: expected [width, height] positive integers, got {size!r}")
    K = _matrix(_get(d, "K", f"{name}."), f"{name}.K", (3, 3))
    dist_block = _get(d, "distortion", f"{name}.")
    model = _get(dist_block, "model", f"{name}.distortion.")
    if model != "opencv":
        raise RigFileError(f"{name}.distortion.model: only 'opencv' is supported, got {model!r}")
    coeffs = _get(dist_block, "coefficients", f"{name}.distortion.")
    if not isinstance(coeffs, list):
        raise RigFileError(f"{name}.distortion.coefficients: expected a list of numbers")
    coeffs = [_number(c, f"{name}.distortion.coefficients[{i}]") for i, c in enumerate(coeffs)]
    try:
        pinhole = PinholeCamera(K=K, image_size=tuple(size), dist=coeffs)
    except UWStereoError as e:
        raise RigFileError(f"{name}.{e}") from None
    port_d = _get(d, "port", f"{name}.")
    if port_d is None:
        return RefractiveCamera(pinhole=pinhole)
    if shared:
        raise RigFileError(f"{name}.port: must be null in a rig with a shared interface (the port is derived from it)")
    types = ("flat",) if version == 1 else tuple(_PORT_TYPES)
    ptype = _get(port_d, "type", f"{name}.port.")
    if ptype not in types:
        raise RigFileError(f"{name}.port.type: rig files of schema_version {version} have "
                           f"{' or '.join(repr(t) for t in types)} ports, got {ptype!r}")
    cls, vectors = _PORT_TYPES[ptype]
    fields = _fields(port_d, cls, vectors, f"{name}.port")  # its errors name the field already
    try:
        port = cls(**fields)
    except UWStereoError as e:
        raise RigFileError(f"{name}.port.{e}") from None
    return RefractiveCamera(pinhole=pinhole, port=port)
