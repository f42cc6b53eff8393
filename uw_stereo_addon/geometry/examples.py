"""Example stereo rigs with the housings the product is specified for, used by the sample projects,
the render-and-detect oracle tests and the benchmarks.

All: two 1600x1200 cameras (about 60 deg horizontal field of view in air), 250 mm apart, converging
by 3 deg, mild barrel distortion, principal points off-centre, sea water (15 degC, 35 psu, 550 nm).
"""

from __future__ import annotations

import numpy as np

from .camera import PinholeCamera
from .dome import DomePort
from .interface import FlatInterface
from .ports import FlatPort, normal_from_tilt, water_index
from .refractive import RefractiveCamera
from .rig import StereoRig

SEA_WATER = round(water_index(temperature_c=15.0, salinity_psu=35.0, wavelength_nm=550.0), 5)

#: name -> (interface distance m, glass thickness m, glass index, tilt deg, tilt azimuth deg); None = in air
HOUSINGS = {
    "thin_close": (0.010, 0.005, 1.492, 0.0, 0.0),    # thin acrylic port right at the lens
    "thick_far": (0.080, 0.030, 1.517, 3.0, 60.0),    # thick glass port far from the lens, 3 deg off axis
    "tilted": (0.040, 0.015, 1.517, 5.0, 30.0),       # port mounted 5 deg off the optical axis
    "air": None,                                      # no housing
}

#: Dome housings: name -> (left dome centre m (the decentring, camera frame), inner radius m,
#: thickness m, glass index); the right dome's decentring is the left's mirrored in x.
DOME_HOUSINGS = {"dome": ((0.0015, -0.001, -0.005), 0.050, 0.007, 1.49)}

#: Shared flat interfaces (cameras in air behind one tank wall): name -> (distance m from the left
#: camera, glass thickness m, glass index, tilt deg, tilt azimuth deg) in the rig frame.
INTERFACES = {"tank": (0.15, 0.010, 1.52, 4.0, 0.0)}


def example_camera(housing: str, side: str) -> RefractiveCamera:
    """The left or right camera of :func:`example_rig` (``side`` 'left' or 'right')."""
    if housing not in HOUSINGS and housing not in DOME_HOUSINGS and housing not in INTERFACES:
        raise KeyError(f"unknown example housing {housing!r}; choose one of "
                       f"{sorted(HOUSINGS) + sorted(DOME_HOUSINGS) + sorted(INTERFACES)}")
    if side == "left":
        pinhole = PinholeCamera(K=[[1380.0, 0.0, 803.2], [0.0, 1376.5, 596.7], [0.0, 0.0, 1.0]],
                                image_size=(1600, 1200), dist=(-0.05, 0.02, 0.0, 0.0, 0.0))
    else:
        pinhole = PinholeCamera(K=[[1392.0, 0.0, 797.9], [0.0, 1392.0, 601.4], [0.0, 0.0, 1.0]],
                                image_size=(1600, 1200), dist=(-0.04, 0.015, 0.0, 0.0, 0.0))
    if housing in DOME_HOUSINGS:
        (cx, cy, cz), radius, t, n_glass = DOME_HOUSINGS[housing]
        centre = (cx if side == "left" else -cx, cy, cz)
        return RefractiveCamera(pinhole=pinhole, port=DomePort(centre_m=centre, inner_radius_m=radius,
                                                               glass_thickness_m=t, n_glass=n_glass,
                                                               n_water=SEA_WATER))
    spec = HOUSINGS.get(housing)
    if spec is None:
        return RefractiveCamera(pinhole=pinhole, port=None)
    d, t, n_glass, tilt, azimuth = spec
    if side == "right":
        azimuth += 180.0  # mirror the tilt, as on a rig with symmetric housings
    return RefractiveCamera(pinhole=pinhole, port=FlatPort(
        normal=normal_from_tilt(tilt, azimuth), interface_distance_m=d, glass_thickness_m=t,
        n_glass=n_glass, n_water=SEA_WATER))


def example_rig(housing: str) -> StereoRig:
    """Both cameras in the housing ``housing`` (a key of :data:`HOUSINGS` or :data:`DOME_HOUSINGS`),
    or both in air behind the shared interface ``housing`` (a key of :data:`INTERFACES`)."""
    yaw = np.radians(3.0)  # the right camera turned towards the left one
    R = np.array([[np.cos(yaw), 0.0, np.sin(yaw)], [0.0, 1.0, 0.0], [-np.sin(yaw), 0.0, np.cos(yaw)]])
    interface = None
    if housing in INTERFACES:
        d, t, n_glass, tilt, azimuth = INTERFACES[housing]
        interface = FlatInterface(normal=normal_from_tilt(tilt, azimuth), distance_m=d, glass_thickness_m=t,
                                  n_glass=n_glass, n_water=SEA_WATER)
    return StereoRig(left=example_camera(housing, "left"), right=example_camera(housing, "right"),
                     R=R, T=[-0.25, 0.0, 0.0], metadata={"name": f"example {housing}"}, interface=interface)
