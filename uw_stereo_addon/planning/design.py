"""A planned stereo rig: what a user knows before buying or building one (sensor, lens, housing,
baseline, toe-in, water), turned into the exact :class:`StereoRig` the planner predicts with.

Design file (JSON, ``"kind": "uw-stereo rig design"``, ``"schema_version": 1``), every length in
millimetres, angles in degrees::

    {"kind": "uw-stereo rig design", "schema_version": 1, "name": "GoPro-like, 300 mm",
     "image_size_px": [1920, 1080], "pixel_pitch_um": 1.55, "focal_length_mm": 3.0,
     "baseline_mm": 300, "toe_in_deg": 3,
     "port": {"type": "flat", "interface_distance_mm": 10, "glass_thickness_mm": 5, "n_glass": 1.49,
              "tilt_deg": 0},
     "water": {"n_water": 1.34}}

``port.type`` is ``"flat"`` or ``"air"`` (no housing: a rig in air). ``water`` is either
``n_water`` or ``temperature_c``, ``salinity_psu``, ``wavelength_nm`` (Quan & Fry 1995).

The cameras are ideal (principal point at the image centre, no distortion, square pixels), the
same in both housings; the rig frame is the left camera's (OpenCV: x right, y down, z forward); the
right camera sits ``baseline_mm`` along +x and is turned towards the left one by ``toe_in_deg``
(the angle between the two optical axes), so X_right = R X_left + T with T = -R (b, 0, 0).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from ..geometry.camera import MAX_IMAGE_PIXELS, PinholeCamera
from ..geometry.ports import FlatPort, normal_from_tilt, water_index
from ..geometry.refractive import RefractiveCamera
from ..geometry.rig import StereoRig
from ..io.arrays import finite_number
from ..io.jsonfile import read_json

KIND = "uw-stereo rig design"
PORT_TYPES = ("flat", "air")


class DesignError(UWStereoError, ValueError):
    """A rig design (file or values) that is incomplete or physically impossible."""


@dataclass(frozen=True, kw_only=True)
class RigDesign:
    """A planned rig (see the module docstring; millimetres and degrees as the names say)."""

    image_size_px: tuple[int, int]
    pixel_pitch_um: float
    focal_length_mm: float
    baseline_mm: float
    toe_in_deg: float = 0.0
    port_type: str = "flat"
    interface_distance_mm: float = 20.0
    glass_thickness_mm: float = 10.0
    n_glass: float = 1.49
    tilt_deg: float = 0.0
    n_water: float = 1.34
    name: str = "planned rig"

    def __post_init__(self):
        w, h = self.image_size_px
        if not (isinstance(w, int) and isinstance(h, int) and w >= 16 and h >= 16):
            raise DesignError(f"image_size_px: expected two whole numbers of at least 16, got {self.image_size_px}")
        if w * h > MAX_IMAGE_PIXELS:
            raise DesignError(f"image_size_px: {w}x{h} px is more than the {MAX_IMAGE_PIXELS // 10**6} megapixels a "
                              f"camera image may have")
        for name in ("pixel_pitch_um", "focal_length_mm", "baseline_mm"):
            if not getattr(self, name) > 0:
                raise DesignError(f"{name}: expected a positive number, got {getattr(self, name)}")
        if not np.isfinite(self.focal_px):
            raise DesignError(f"focal_length_mm / pixel_pitch_um: a focal length of {self.focal_length_mm} mm over "
                              f"{self.pixel_pitch_um} um pixels is beyond the floats")
        if not -45.0 < self.toe_in_deg < 45.0:
            raise DesignError(f"toe_in_deg: expected an angle between the optical axes of -45 to 45 deg, got "
                              f"{self.toe_in_deg}")
        if self.port_type not in PORT_TYPES:
            raise DesignError(f"port.type: expected one of {', '.join(PORT_TYPES)}, got {self.port_type!r} (dome "
                              f"ports are not in the planner yet)")

    @property
    def focal_px(self) -> float:
        """Focal length in pixels."""
        return self.focal_length_mm * 1e3 / self.pixel_pitch_um

    def camera(self, side: str) -> RefractiveCamera:
        """The ``side`` ('left' or 'right') camera in its housing."""
        w, h = self.image_size_px
        f = self.focal_px
        pinhole = PinholeCamera(K=[[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]], image_size=(w, h))
        if self.port_type == "air":
            return RefractiveCamera(pinhole=pinhole, port=None)
        port = FlatPort(normal=normal_from_tilt(self.tilt_deg, 0.0 if side == "left" else 180.0),
                        interface_distance_m=self.interface_distance_mm * 1e-3,
                        glass_thickness_m=self.glass_thickness_mm * 1e-3, n_glass=self.n_glass, n_water=self.n_water)
        return RefractiveCamera(pinhole=pinhole, port=port)

    def rig(self) -> StereoRig:
        """The exact rig of this design (housing errors as :class:`HousingGeometryError`)."""
        yaw = np.radians(self.toe_in_deg)  # the right camera turned towards the left one, about y
        R = np.array([[np.cos(yaw), 0.0, np.sin(yaw)], [0.0, 1.0, 0.0], [-np.sin(yaw), 0.0, np.cos(yaw)]])
        T = -R @ np.array([self.baseline_mm * 1e-3, 0.0, 0.0])
        return StereoRig(left=self.camera("left"), right=self.camera("right"), R=R, T=T,
                         metadata={"name": self.name, "design": self.to_dict()})

    def to_dict(self) -> dict:
        d = asdict(self)
        port = {"type": d.pop("port_type")}
        for key in ("interface_distance_mm", "glass_thickness_mm", "n_glass", "tilt_deg"):
            value = d.pop(key)
            if port["type"] == "flat":
                port[key] = value
        water = {"n_water": d.pop("n_water")}
        return {"kind": KIND, "schema_version": 1, **d, "image_size_px": list(self.image_size_px), "port": port,
                "water": water}

    @classmethod
    def from_dict(cls, data, source: str = "design") -> RigDesign:
        """A design from its JSON form; each error names ``source`` and the field."""
        if not isinstance(data, dict):
            raise DesignError(f"{source}: expected a JSON object, got {type(data).__name__}")
        if data.get("kind") != KIND:
            raise DesignError(f"{source}: kind is {data.get('kind')!r}, expected {KIND!r} (a rig file goes to "
                              f"--rig, a design to --design)")
        if data.get("schema_version") != 1:
            raise DesignError(f"{source}: schema_version {data.get('schema_version')!r} is not 1")

        def number(obj, key, default=None, where=""):
            if key not in obj:
                if default is None:
                    raise DesignError(f"{source}: {where}{key} is missing")
                return default
            return finite_number(obj[key], f"{source}: {where}{key}", DesignError)

        size = data.get("image_size_px")
        if not (isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                                  for v in size)):
            raise DesignError(f"{source}: image_size_px: expected [width, height] in whole pixels, got {size!r}")
        port = data.get("port", {"type": "flat"})
        water = data.get("water", {})
        if not isinstance(port, dict) or not isinstance(water, dict):
            raise DesignError(f"{source}: port and water must be JSON objects")
        if "n_water" in water:
            n_water = number(water, "n_water", where="water.")
        else:
            n_water = water_index(number(water, "temperature_c", 20.0, "water."),
                                  number(water, "salinity_psu", 35.0, "water."),
                                  number(water, "wavelength_nm", 550.0, "water."))
        defaults = cls.__dataclass_fields__
        flat = {k: number(port, k, defaults[k].default, "port.")
                for k in ("interface_distance_mm", "glass_thickness_mm", "n_glass", "tilt_deg")}
        name = data.get("name", "planned rig")
        try:
            return cls(image_size_px=(size[0], size[1]), pixel_pitch_um=number(data, "pixel_pitch_um"),
                       focal_length_mm=number(data, "focal_length_mm"), baseline_mm=number(data, "baseline_mm"),
                       toe_in_deg=number(data, "toe_in_deg", 0.0), port_type=port.get("type", "flat"),
                       n_water=n_water, name=str(name), **flat)
        except DesignError as e:
            raise DesignError(f"{source}: {e}") from None

    @classmethod
    def load_json(cls, path) -> RigDesign:
        path = Path(path)
        return cls.from_dict(read_json(path, DesignError, what="design file"), str(path))
