"""``handtrack report RUN_DIR``: one self-contained page, checked in headless Chromium."""

import base64
import dataclasses
import re
import shutil

import cv2
import numpy as np
import pytest

from handtrack.io import read_poses, write_poses
from handtrack.report import PLOT_IDS, STILL_IDS, STILL_WIDTH, frame_runs


def chromium_path():
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report(tracked_run, tmp_path_factory):
    """The report of the shared tracked run, written by the command into a copy of it."""
    from handtrack.cli import main

    run = tmp_path_factory.mktemp("report") / "run"
    shutil.copytree(tracked_run, run)
    assert main(["report", str(run)]) == 0
    return run / "report.html"


def test_frame_runs():
    assert frame_runs(np.array([3, 4, 5, 9, 11, 12])) == [(3, 5), (9, 9), (11, 12)]
    assert frame_runs(np.array([], int)) == []


def test_report_is_one_self_contained_page(report):
    page = report.read_text()
    for id_ in PLOT_IDS + STILL_IDS:
        assert f'id="{id_}"' in page, id_
    # every image is inlined; nothing is fetched (no URL, no script, no stylesheet link)
    sources = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert sources and all(s.startswith("data:") for s in sources), sources
    assert "<script" not in page and "http://" not in page and "https://" not in page
    assert "poses.json keeps no per-frame residual" in page
    assert "8 (frames 0 to 7)" in page and "at 30 fps" in page
    # no detector ran, so no confidence: the stills are the first frame and the jumpiest
    assert "first frame: frame 0" in page and "largest keypoint motion" in page
    # the stills are the overlay's frames, decodable PNGs
    png = re.search(r'id="still-best" src="data:image/png;base64,([^"]+)"', page).group(1)
    image = cv2.imdecode(np.frombuffer(base64.b64decode(png), np.uint8), cv2.IMREAD_COLOR)
    assert image.shape[1] == STILL_WIDTH and image.std() > 5  # the 160 px frame enlarged


def test_report_summarises_lost_frames_and_confidence(tracked_run, tmp_path):
    poses = read_poses(tracked_run / "poses.json")
    n = len(poses)
    conf = np.linspace(0.9, 0.1, n)
    lost = np.zeros(n, bool)
    lost[[2, 3, 6]] = True
    write_poses(tmp_path / "poses.json", dataclasses.replace(poses, confidence=conf, lost=lost))
    from handtrack.report import write_report

    page = write_report(tmp_path).read_text()
    assert "3 of 8 (2-3, 6)" in page
    assert "min 0.10, median 0.50" in page
    assert "most confident: frame 0" in page and "least confident: frame 7" in page
    assert "overlay.mp4 not found" in page  # no video here: said, not failed


def test_report_bad_input(tracked_run, tmp_path, cli):
    cli.one_line_error(["report", tmp_path / "nothing"], "nothing", "no such folder")
    cli.one_line_error(["report", tmp_path], "poses.json")
    run = tmp_path / "run"
    shutil.copytree(tracked_run, run)
    (run / "report.html").write_text("keep")
    cli.one_line_error(["report", run], "report.html", "--force")
    assert (run / "report.html").read_text() == "keep"
    assert cli(["report", run, "--force"]) == 0
    assert (run / "report.html").read_text().startswith("<!DOCTYPE html>")


@pytest.mark.skipif(chromium_path() is None,
                    reason="chromium is not installed (apt-get install chromium)")
def test_report_renders_in_headless_chromium(report, tmp_path):
    """The page loads without a console error or a request beyond itself, every plot and
    still decodes, and the screenshot is not blank."""
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="playwright is not installed (the dev extra)")
    errors, requests = [], []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1000, "height": 800})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(report.as_uri(), wait_until="load")
            widths = page.evaluate(
                "ids => ids.map(id => { const i = document.getElementById(id);"
                " return i && i.complete ? i.naturalWidth : 0; })",
                list(PLOT_IDS + STILL_IDS))
            shot = page.screenshot(full_page=True)
        finally:
            browser.close()
    assert errors == []
    assert [u for u in requests if not u.startswith("data:")] == [report.as_uri()]
    assert all(w > 100 for w in widths), dict(zip(PLOT_IDS + STILL_IDS, widths, strict=True))
    image = cv2.imdecode(np.frombuffer(shot, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert image.shape[0] > 2000  # the whole page: summary, four plots, two stills
    assert image.std() > 20  # not a blank page (a white page has std 0)
    (tmp_path / "report.png").write_bytes(shot)
