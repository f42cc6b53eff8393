"""uw-stereo core: refractive (flat-port) underwater stereo photogrammetry.

This package never imports bpy, mathutils, gpu or bmesh: it is plain Python + numpy (scipy, cv2 and
pycolmap where a module needs them), usable from ``python -m uw_stereo_addon``, from tests and from
the Blender operators, which are a thin layer over it (tests/core/test_no_bpy.py enforces this).

Modules:

- ``camera``: PinholeCamera (K, OpenCV distortion, exact undistortion);
- ``housing``: FlatPort (port normal, distance, glass thickness, indices), water index formula;
- ``refractive``: RefractiveCamera, exact back- and forward projection through the port;
- ``rig``: StereoRig (two cameras + R, T), JSON and OpenCV YAML files;
- ``refraction_table``: how far refraction moves image points against a pinhole, over distance;
- ``errors``, ``files``, ``arrays``: exceptions, atomic writes, shape checks.

Conventions (docs/conventions.md): metres, OpenCV camera frame (x right, y down, z forward), OpenCV
pixels ((0, 0) is the centre of the top-left pixel), X_right = R @ X_left + T.
"""

from .errors import CalibrationError, CameraModelError, HousingGeometryError, RigFileError, ShapeError, UWStereoError
from .geometry.camera import PinholeCamera
from .geometry.ports import FlatPort, normal_from_tilt, water_index
from .geometry.refractive import Projection, Rays, RefractiveCamera, refract
from .geometry.rig import StereoRig

__all__ = [
    "CalibrationError", "CameraModelError", "FlatPort", "HousingGeometryError", "PinholeCamera", "Projection", "Rays",
    "RefractiveCamera", "RigFileError", "ShapeError", "StereoRig", "UWStereoError", "normal_from_tilt",
    "refract", "water_index",
]
