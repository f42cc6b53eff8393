"""report.html (io.html): one self-contained file that parses, embeds every picture as a data: URI,
shows a warning holding markup as text, and is not replaced without overwrite; built here from small
synthetic inputs (the calibration report's and a run's), the sample calibration's own report.html is
checked in test_calibration_truth.py."""

import base64
from html.parser import HTMLParser

import numpy as np
import pytest

from uw_stereo_addon.calibration.report import PICTURES, plot_coverage, plot_residuals, write_html_report
from uw_stereo_addon.io.files import OutputExistsError
from uw_stereo_addon.io.html import Picture, Table, Text, Warnings, markdown_blocks, write_html
from uw_stereo_addon.project.clicks import Clicked
from uw_stereo_addon.project.results import Result, write_run_html

SIZE = (320, 240)
EVIL = "glass <script>alert('x')</script> & too thin"


class Page(HTMLParser):
    """Collects the tags, the img sources, the text and anything the parser could not match."""

    def __init__(self):
        super().__init__()
        self.tags, self.sources, self.text, self.open = [], [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "img":
            self.sources.append(dict(attrs)["src"])
        elif tag not in ("meta", "br"):
            self.open.append(tag)

    def handle_endtag(self, tag):
        assert self.open and self.open.pop() == tag, f"</{tag}> closes nothing"

    def handle_data(self, data):
        self.text.append(data)


def parse(path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    assert not page.open, page.open  # every element closed
    return page


def check_self_contained(path, pictures):
    page = parse(path)
    assert "script" not in page.tags and "link" not in page.tags
    assert len(page.sources) == len(pictures)
    for src, picture in zip(page.sources, pictures):
        assert src.startswith("data:image/png;base64,")  # no src= pointing to a file
        assert base64.b64decode(src.split(",", 1)[1]) == picture.read_bytes()
    text = "".join(page.text)
    assert EVIL in text  # the warning shown as text, not run
    assert "<script>" not in path.read_text(encoding="utf-8")
    return text


def pictures(folder, rng):
    points = [rng.uniform((0, 0), SIZE, (20, 2)) for _ in range(3)]
    res = [rng.normal(0, 0.2, (20, 2)) for _ in range(3)]
    for side in ("left", "right"):
        plot_coverage(SIZE, points, folder / f"coverage_{side}.png", title=side)
        plot_residuals(SIZE, points, res, folder / f"residuals_{side}.png", title=side)
    return [folder / name for name in PICTURES]


def test_page_blocks_and_refusal(tmp_path, rng):
    png = pictures(tmp_path, rng)[0]
    sections = [("Warnings", [Warnings([EVIL])]),
                ("Numbers", [Text("a & b"), Table(["name", "value"], [["d <mm>", 1.5], ["tilt", "0.2"]])]),
                ("Pictures", [Picture(png, "coverage")])]
    path = write_html(tmp_path / "report.html", "A <title>", sections)
    text = check_self_contained(path, [png])
    assert "A <title>" in text and "d <mm>" in text and "a & b" in text
    before = path.read_text()
    with pytest.raises(OutputExistsError):
        write_html(path, "other", [])
    assert path.read_text() == before
    write_html(path, "other", [], overwrite=True)
    assert "other" in path.read_text()


def test_markdown_blocks():
    blocks = markdown_blocks("# T\n\npara\n\n| a | b |\n|---|---:|\n| 1 | 2 |\n\nWarnings:\n\n- w1\n- w2\n"
                             "  warning: w3\n")
    assert [type(b).__name__ for b in blocks] == ["Text", "Table", "Warnings", "Warnings"]
    assert blocks[1].header == ["a", "b"] and blocks[1].rows == [["1", "2"]]
    assert blocks[2].items == ["w1", "w2"] and blocks[3].items == ["w3"]


def synthetic_report(warnings):
    return {"in_air": {"rms_px": {"left": 0.1, "right": 0.12, "stereo": 0.11}, "baseline_mm": 200.0},
            "underwater": {"rms_px": 0.2, "iterations": 7, "warnings": warnings,
                           "parameters": {"left.interface_distance_m": {"value": 0.03, "sigma": 0.001},
                                          "n_water": {"value": 1.339, "sigma": 0.001}}},
            "baseline_pinhole": None, "baseline_selfcal": None,
            "board_reconstruction": {"refractive": {"mean_mm": 0.1, "max_mm": 0.3, "min_mm": 0.0, "sigma_mm": 0.05,
                                                    "scale_error_mean_pct": 0.01, "scale_error_max_pct": 0.02}},
            "per_view": [{"view": "0001.png", "left": {"mean_px": 0.1, "sigma_px": 0.05, "max_px": 0.3},
                          "right": {"mean_px": 0.1, "sigma_px": 0.05, "max_px": 0.3}}]}


def test_calibration_report_html(tmp_path, rng):
    pngs = pictures(tmp_path, rng)
    path = write_html_report(tmp_path, synthetic_report([EVIL]))
    assert path == tmp_path / "report.html"
    text = check_self_contained(path, pngs)
    assert "Board reconstruction" in text and "0001.png" in text and "interface_distance (mm)" in text
    with pytest.raises(OutputExistsError):
        write_html_report(tmp_path, synthetic_report([EVIL]))
    write_html_report(tmp_path, synthetic_report([EVIL]), overwrite=True)


def test_run_report_html(tmp_path, rng):
    calibration = tmp_path / "calibration"
    calibration.mkdir()
    pngs = pictures(calibration, rng)
    clicked = Clicked("bar", "0000.png", "bar 1", "length")
    result = Result(clicked, np.zeros((2, 2)), np.zeros((2, 2)), 500.3, 0.4, 0.3, 0.2, 1.5, 0.1, 0.05,
                    np.array([[0.0, 0.0, 1.5], [0.5, 0.0, 1.5]]), ["curve <b>"],
                    true_mm=500.0)
    lines = ["calibration: in air RMS 0.100 px (20 pairs), underwater RMS 0.200 px (16 pairs)",
             f"  warning: {EVIL}"]
    path = write_run_html(tmp_path / "report.html", "flat <port>", lines, [result], calibration)
    text = check_self_contained(path, pngs)
    assert "bar 1 (bar/0000.png): curve <b>" in text  # a measurement's warning
    assert "500.30" in text and "+0.30" in text and "lengths: 1" in text  # value, error, summary
    with pytest.raises(OutputExistsError):
        write_run_html(tmp_path / "report.html", "x", lines, [result], calibration)
