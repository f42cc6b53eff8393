"""The extension's Text datablocks (names.py: RIG_TEXT, CALIBRATION_TEXT, POSES_TEXT, ...): one per
kind, reused. Writing a kind again clears and refills its text; it never makes a second one
("UW Stereo Refraction.md.001")."""

import bpy


def write_text(name: str, content: str) -> bpy.types.Text:
    """The local Text datablock ``name`` (created only when the file has none of that name) holding
    exactly ``content``; returns it."""
    text = bpy.data.texts.get((name, None)) or bpy.data.texts.new(name)  # (name, None): not a linked one
    text.clear()
    text.write(content)
    return text
