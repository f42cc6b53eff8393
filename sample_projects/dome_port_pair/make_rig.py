"""Regenerate rig.json of the dome_port_pair sample project: the flat sample's two 1600x1200 cameras
(250 mm apart, slightly converged) in dome-port housings, each dome decentred as real ones are: the
left 1.8 mm off the axis and its lens 5 mm in front of the dome centre, the right 1.3 mm off the
axis and 3 mm behind it; acrylic domes of 50 mm inner radius, 7 and 6 mm thick.

    python sample_projects/dome_port_pair/make_rig.py [--overwrite]
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from uw_stereo_addon import PinholeCamera, RefractiveCamera, StereoRig, water_index  # noqa: E402
from uw_stereo_addon.geometry.dome import DomePort  # noqa: E402


def make_rig() -> StereoRig:
    n_water = round(water_index(temperature_c=15.0, salinity_psu=35.0, wavelength_nm=550.0), 5)
    left = RefractiveCamera(
        pinhole=PinholeCamera(K=[[1380.0, 0.0, 803.2], [0.0, 1380.0, 596.7], [0.0, 0.0, 1.0]],
                              image_size=(1600, 1200), dist=(-0.05, 0.02, 0.0, 0.0, 0.0)),
        port=DomePort(centre_m=(0.0015, -0.001, -0.005), inner_radius_m=0.050, glass_thickness_m=0.007,
                      n_glass=1.492, n_water=n_water))
    right = RefractiveCamera(
        pinhole=PinholeCamera(K=[[1392.0, 0.0, 797.9], [0.0, 1392.0, 601.4], [0.0, 0.0, 1.0]],
                              image_size=(1600, 1200), dist=(-0.04, 0.015, 0.0, 0.0, 0.0)),
        port=DomePort(centre_m=(-0.0012, 0.0005, 0.003), inner_radius_m=0.050, glass_thickness_m=0.006,
                      n_glass=1.492, n_water=n_water))
    yaw = np.radians(3.0)  # the right camera turned 3 degrees towards the left one (converging)
    R = np.array([[np.cos(yaw), 0.0, np.sin(yaw)], [0.0, 1.0, 0.0], [-np.sin(yaw), 0.0, np.cos(yaw)]])
    return StereoRig(left=left, right=right, R=R, T=[-0.25, 0.0, 0.0],
                     metadata={"name": "dome_port_pair", "note": "synthetic sample rig, sea water 15 degC 35 psu"})


if __name__ == "__main__":
    out = Path(__file__).with_name("rig.json")
    make_rig().save_json(out, overwrite="--overwrite" in sys.argv)
    print(f"wrote {out}")
