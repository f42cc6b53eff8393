"""The names of what the extension puts into a .blend (objects, collections, texts, images,
materials), in one place: the operators, the panels, the scripts (scripts/uw_job.py) and the tests
take them from here.

Sides are "Left" / "Right" (:data:`SIDES`), as they appear in the names.
"""

from pathlib import Path

SIDES = ("Left", "Right")

# ---- the virtual housing rig (rig_builder)
RIG_COLLECTION = "UW Stereo Rig"
RIG_ROOT = "UW Rig"
WATER = "UW Water"
WATER_MEDIUM = "UW Water Medium"  # the water's volume material (water.py)
MARINE_SNOW = "UW Marine Snow"  # the specks' object, mesh and material (water.py)


def frame(side: str) -> str:
    """The empty in that camera's OpenCV frame."""
    return f"UW {side} Frame"


def camera(side: str) -> str:
    """The Blender camera object (and its camera data)."""
    return f"UW {side} Camera"


def port(side: str, surface: str) -> str:
    """A glass surface of that camera's port, ``surface`` "Inner" or "Outer" (object, mesh, material)."""
    return f"UW {side} Port {surface}"


LEFT_FRAME, RIGHT_FRAME = frame("Left"), frame("Right")
LEFT_CAMERA, RIGHT_CAMERA = camera("Left"), camera("Right")

# ---- synthetic scenes and renders (scene_builder, render)
TARGETS_COLLECTION = "UW Stereo Targets"
TARGET = "UW Target"
SUN = "UW Sun"
WORLD = "UW World"

# ---- texts and images
RIG_TEXT = "UW Stereo Rig.json"  # the default of the scene's Rig Text setting
CALIBRATION_TEXT = "UW Stereo Calibration.md"
POSES_TEXT = "UW Stereo Poses.json"
REFRACTION_TEXT = "UW Stereo Refraction.md"
RECTIFICATION_TEXT = "UW Stereo Rectification.json"
PREVIEW_IMAGE = "UW Stereo Rectified Preview"
SUMMARY_TEXT = "UW Stereo Summary"  # the main job's results (scripts/uw_job.py)

# ---- measurements and reconstructions
MEASUREMENTS = "UW Measurements"  # the collection of the measurements' polylines
RECONSTRUCTION = "UW Reconstruction"  # the collection of the surfaces and models
POINTS = "UW Points"  # the main job's clicked points, one mesh (scripts/uw_job.py)


def surface(set_label: str, pair_name: str) -> str:
    """The mesh object of a pair's dense surface (the operator and the main job give the same name)."""
    return f"UW Surface {set_label} {Path(pair_name).stem}"


def model(label: str) -> str:
    """The mesh object of a multi-pair model (``label``: the set's folder name)."""
    return f"UW Model {label}"
