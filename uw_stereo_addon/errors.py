"""Exceptions of the uw-stereo core.

Every error the core raises on bad input is a subclass of :class:`UWStereoError`, so the Blender
operators can catch exactly these, report them to the user and cancel, while anything unexpected
still propagates with its traceback. Messages name the offending field and say what to do next.
"""


class UWStereoError(Exception):
    """Base class of every error the uw-stereo core raises on bad input."""


class CameraModelError(UWStereoError, ValueError):
    """Invalid pinhole intrinsics, distortion or image size."""


class HousingGeometryError(UWStereoError, ValueError):
    """Invalid flat-port housing: normal, distances or refractive indices."""


class CalibrationError(UWStereoError, ValueError):
    """A calibration that cannot be run on the data given, or that did not converge."""


class RigFileError(UWStereoError, ValueError):
    """A rig/calibration file that is missing fields, has the wrong schema or impossible values."""


class ShapeError(UWStereoError, ValueError):
    """An array argument with the wrong shape (the message names the argument)."""


class ValueRangeError(UWStereoError, ValueError):
    """A number outside the range it must lie in, or not finite (the message names it)."""
