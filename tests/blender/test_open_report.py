"""Calibrate > Open Report: the calibration's report.html opened in the web browser, or a clear
error where there is none (and a warning where no browser exists, never a traceback)."""

import webbrowser

import bpy
import pytest


def test_open_report_opens_the_html_or_says_what_is_missing(addon, tmp_path, monkeypatch):
    s = bpy.context.scene.uw_stereo
    s.calibration_dir = str(tmp_path)
    with pytest.raises(RuntimeError, match="no report there yet; calibrate first"):
        bpy.ops.uw_stereo.open_report()
    (tmp_path / "report.html").write_text("<html><body>report</body></html>")
    opened = []
    monkeypatch.setattr(webbrowser, "open", lambda url: opened.append(url) or True)
    assert bpy.ops.uw_stereo.open_report() == {'FINISHED'}
    assert opened == [(tmp_path / "report.html").resolve().as_uri()]
    monkeypatch.setattr(webbrowser, "open", lambda url: False)  # a machine without a browser
    assert bpy.ops.uw_stereo.open_report() == {'CANCELLED'}
