"""Regenerate rig.json of the dome_port_pair sample project: the flat sample's two 1600x1200 cameras
(250 mm apart, slightly converged; sample_projects/flat_port_pair/make_rig.py) in dome-port housings,
each dome decentred as real ones are: the left 1.8 mm off the axis and its lens 5 mm in front of the
dome centre, the right 1.3 mm off the axis and 3 mm behind it; acrylic domes of 50 mm inner radius,
7 and 6 mm thick.

    python sample_projects/dome_port_pair/make_rig.py [--overwrite]
"""

import dataclasses
import importlib.util
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from uw_stereo_addon import DomePort, StereoRig  # noqa: E402

#: side -> (dome centre in the camera frame m, thickness m)
DOMES = {"left": ((0.0015, -0.001, -0.005), 0.007), "right": ((-0.0012, 0.0005, 0.003), 0.006)}


def make_rig() -> StereoRig:
    spec = importlib.util.spec_from_file_location("flat_make_rig", REPO / "sample_projects" / "flat_port_pair" /
                                                  "make_rig.py")
    flat_module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(flat_module)
    flat = flat_module.make_rig()
    cams = {}
    for side, (centre, thickness) in DOMES.items():
        cam = getattr(flat, side)
        cams[side] = dataclasses.replace(cam, port=DomePort(centre_m=centre, inner_radius_m=0.050,
                                                            glass_thickness_m=thickness, n_glass=1.492,
                                                            n_water=cam.port.n_water))
    return StereoRig(left=cams["left"], right=cams["right"], R=flat.R, T=flat.T,
                     metadata={"name": "dome_port_pair", "note": "synthetic sample rig, sea water 15 degC 35 psu"})


if __name__ == "__main__":
    out = Path(__file__).with_name("rig.json")
    make_rig().save_json(out, overwrite="--overwrite" in sys.argv)
    print(f"wrote {out}")
