"""Regenerate rig.json of the flat_port_pair sample project: two 1600x1200 cameras (about 60 deg
horizontal field of view in air) in flat-port housings, 250 mm apart, slightly converged. The left
housing has a thin port close to the lens, the right one a thick, tilted port farther away: the two
cases the calibration accuracy is specified for.

    python sample_projects/flat_port_pair/make_rig.py [--overwrite]
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from uw_stereo_addon import FlatPort, PinholeCamera, RefractiveCamera, StereoRig, normal_from_tilt, water_index  # noqa: E402


def make_rig() -> StereoRig:
    n_water = round(water_index(temperature_c=15.0, salinity_psu=35.0, wavelength_nm=550.0), 5)
    left = RefractiveCamera(
        pinhole=PinholeCamera(K=[[1380.0, 0.0, 803.2], [0.0, 1380.0, 596.7], [0.0, 0.0, 1.0]],
                              image_size=(1600, 1200), dist=(-0.05, 0.02, 0.0, 0.0, 0.0)),
        port=FlatPort(normal=normal_from_tilt(0.0), interface_distance_m=0.025, glass_thickness_m=0.008,
                      n_glass=1.492, n_water=n_water))
    right = RefractiveCamera(
        pinhole=PinholeCamera(K=[[1392.0, 0.0, 797.9], [0.0, 1392.0, 601.4], [0.0, 0.0, 1.0]],
                              image_size=(1600, 1200), dist=(-0.04, 0.015, 0.0, 0.0, 0.0)),
        port=FlatPort(normal=normal_from_tilt(2.0, 60.0), interface_distance_m=0.070, glass_thickness_m=0.025,
                      n_glass=1.517, n_water=n_water))
    yaw = np.radians(3.0)  # the right camera turned 3 degrees towards the left one (converging)
    R = np.array([[np.cos(yaw), 0.0, np.sin(yaw)], [0.0, 1.0, 0.0], [-np.sin(yaw), 0.0, np.cos(yaw)]])
    return StereoRig(left=left, right=right, R=R, T=[-0.25, 0.0, 0.0],
                     metadata={"name": "flat_port_pair", "note": "synthetic sample rig, sea water 15 degC 35 psu"})


if __name__ == "__main__":
    out = Path(__file__).with_name("rig.json")
    make_rig().save_json(out, overwrite="--overwrite" in sys.argv)
    print(f"wrote {out}")
