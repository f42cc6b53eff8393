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
ORACLE_PLANE = "UW Oracle Plane"  # the per-pixel oracle's plane, object, mesh and material (pixel_oracle)

# ---- texts and images
RIG_TEXT = "UW Stereo Rig.json"  # the default of the scene's Rig Text setting
CALIBRATION_TEXT = "UW Stereo Calibration.md"
POSES_TEXT = "UW Stereo Poses.json"
REFRACTION_TEXT = "UW Stereo Refraction.md"
RECTIFICATION_TEXT = "UW Stereo Rectification.json"
PREVIEW_IMAGE = "UW Stereo Rectified Preview"
SUMMARY_TEXT = "UW Stereo Summary"  # the main job's results (scripts/uw_job.py)
SURVEY_TEXT = "UW Stereo Survey.md"  # the last survey's summary (survey_ops)

# ---- measurements and reconstructions
MEASUREMENTS = "UW Measurements"  # the collection of the measurements' polylines
RECONSTRUCTION = "UW Reconstruction"  # the collection of the surfaces and models
SURVEY = "UW Survey"  # the collection of a loaded survey's surfaces, one child collection per pair
SURVEY_MODELS = "UW Survey Models"  # a loaded survey's set models (merged surfaces, Z-up world), one object per set
POINTS = "UW Points"  # the main job's clicked points, one mesh (scripts/uw_job.py)


# ---- the planner's view of the predicted precision (plan_ops): a collection inside the rig's, its
# objects in the rig frame (children of "UW Left Frame")
PLAN_COLLECTION = "UW Plan"
PLAN_MATERIAL = "UW Plan Colours"  # shows the colour attribute below (Material Preview, Rendered)
PLAN_LEGEND = "UW Plan Legend"  # the colour bar's mesh object
PLAN_TITLE = "UW Plan Legend Title"
PLAN_COLOUR = "uw_colour"  # corner colour attribute, one colour per face (Solid shading: Color > Attribute)
PLAN_VALUE = "uw_value_mm"  # face float attribute: the value a face is coloured by (mm)
PLAN_POINT_VALUE = "uw_point_value_mm"  # point float attribute: the prediction at the grid point (mm)


def plan_slice(label: str) -> str:
    """The mesh object of one slice of the planner's volume (``label``: "horizontal", "range 2 m"...)."""
    return f"UW Plan {label.capitalize()}"


def plan_label(index: int) -> str:
    """The text object of the legend's ``index``-th value (0: the smallest)."""
    return f"UW Plan Legend Value {index}"


def surface(set_label: str, pair_name: str) -> str:
    """The mesh object of a pair's dense surface (the operator and the main job give the same name)."""
    return f"UW Surface {set_label} {Path(pair_name).stem}"


def survey_surface(set_label: str, pair_name: str) -> str:
    """The mesh object of a loaded survey pair's surface."""
    return f"UW Survey {set_label} {Path(pair_name).stem}"


def survey_model(set_label: str) -> str:
    """The mesh object of a loaded survey set's merged model."""
    return f"UW Survey Model {set_label}"


def model(label: str) -> str:
    """The mesh object of a multi-pair model (``label``: the set's folder name)."""
    return f"UW Model {label}"
