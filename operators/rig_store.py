"""Bridge: the scene's StereoRig, kept as JSON in a Text datablock so it is saved in the .blend."""

import json

import bpy

from ..uw_stereo_addon import RigFileError, StereoRig
from .texts import write_text


def stored_rig_text(scene):
    """The Text datablock holding the scene's rig, or None."""
    return bpy.data.texts.get(scene.uw_stereo.rig_text)


def load_stored_rig(scene) -> StereoRig:
    """The scene's rig; raises RigFileError if there is none or the stored JSON is damaged."""
    text = stored_rig_text(scene)
    if text is None:
        raise RigFileError(f"no rig is stored in this scene (no text '{scene.uw_stereo.rig_text}'); load one first")
    try:
        data = json.loads(text.as_string())
    except json.JSONDecodeError as e:
        raise RigFileError(f"text '{text.name}': the stored rig is not valid JSON ({e.msg})") from None
    return StereoRig.from_dict(data)


def store_rig(scene, rig: StereoRig) -> bpy.types.Text:
    """Write ``rig`` into the scene's rig Text datablock (created if needed, else replaced: texts.py)."""
    name = scene.uw_stereo.rig_text
    return write_text(name, json.dumps(rig.to_dict(), indent=2, allow_nan=False) + "\n")
