"""HTML reports: the demo's page (parsed, and as a headless browser shows it) and the pytest plugin's output."""
import base64
import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import numpy as np
import pytest
from pngcheck import PNG_SIGNATURE, assert_drawn_png

from hydrahil.metrics.html_report import report_page, summary_table

pytest_plugins = ["pytester"]

HYDRAHIL = [sys.executable, "-m", "hydrahil"]


class _Page(HTMLParser):
    """The page's tags, the text of its headings, its tables' rows and its images' sources."""

    def __init__(self, text):
        super().__init__()
        self.tags, self.headings, self.rows, self.images, self._text, self._row = [], [], [], [], None, None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag in ("h1", "h2", "h3", "th", "td"):
            self._text = []
        if tag == "tr":
            self._row = []
        if tag == "img":
            self.images.append(dict(attrs)["src"])

    def handle_data(self, data):
        if self._text is not None:
            self._text.append(data)

    def handle_endtag(self, tag):
        if tag in ("h1", "h2", "h3"):
            self.headings.append("".join(self._text))
            self._text = None
        elif tag in ("th", "td") and self._row is not None and self._text is not None:
            self._row.append("".join(self._text))
            self._text = None
        elif tag == "tr" and self._row is not None:
            self.rows.append(self._row)
            self._row = None


@pytest.fixture(scope="module")
def demo_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report") / "run"
    result = subprocess.run([*HYDRAHIL, "demo", "--clock", "virtual", "--duration", "0.5", "--plot", "none", "--json",
                             "--report", str(folder)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return folder, json.loads(result.stdout)


def test_the_demo_page_holds_summary_plot_and_bus_statistics(demo_report):
    folder, summary = demo_report
    assert summary["report"] == str(folder / "index.html")
    page = _Page((folder / "index.html").read_text(encoding="utf-8"))
    assert page.headings[:4] == ["hydrahil demo: valve-cylinder / robust-pi (virtual clock)", "Summary", "Plots",
                                 "Bus statistics"]
    cells = {row[0]: row[1] for row in page.rows if len(row) == 2}
    assert float(cells["itse"]) == pytest.approx(summary["itse"], rel=1e-5)
    assert int(cells["plant_cycles"]) == summary["plant_cycles"] == 500
    assert cells["model"] == "valve-cylinder"
    messages = {row[0]: row for row in page.rows if len(row) == 5}
    assert messages["PlantMotion"][1:3] == ["0x100", "1"]
    assert float(messages["all cyclic messages"][4]) == pytest.approx(summary["bus_load_1mbit_worst_case"], rel=1e-5)
    sent = {row[0]: row for row in page.rows if len(row) == 4 and row[0] in ("plant", "controller")}
    assert int(sent["plant"][1]) > 1500 and int(sent["controller"][1]) > 450
    # the plot is in the page itself, the same PNG as run.png beside it
    assert len(page.images) == 1 and page.images[0].startswith("data:image/png;base64,")
    png = base64.b64decode(page.images[0].split(",", 1)[1])
    assert png[:8] == PNG_SIGNATURE and png == (folder / "run.png").read_bytes()
    assert_drawn_png(folder / "run.png")
    # nothing to fetch: no scripts, no style sheets, no other source
    assert not [tag for tag, attrs in page.tags if tag in ("script", "link", "iframe")]
    assert not [attrs for _, attrs in page.tags if any(attrs.get(key, "").startswith(("http", "//", "file"))
                                                       for key in ("src", "href"))]


def test_cells_are_escaped_and_nested_dicts_are_tables():
    page = report_page("<run>", {"fault": "<none>", "spread_us": {"p50": 198.0, "p99": float("nan")}, "n": 3}, {})
    parsed = _Page(page)
    assert parsed.headings[0] == "<run>" and "<none>" not in page and "&lt;none&gt;" in page
    assert ["p50", "198"] in parsed.rows and ["p99", "-"] in parsed.rows
    assert summary_table({"ok": True}).count("<tr>") == 1


def test_a_report_folder_that_is_a_file_is_one_error_line(tmp_path):
    file = tmp_path / "taken"
    file.write_text("")
    result = subprocess.run([*HYDRAHIL, "demo", "--clock", "virtual", "--duration", "0.05", "--plot", "none",
                             "--report", str(file)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [f"error: --report {file} is a file; give a folder for the report"]


def _chromium():
    """The path of a headless-capable chromium; installed with apt where this user may; skip or (CI) fail."""
    names = ("chromium", "chromium-browser", "google-chrome")
    found = next((shutil.which(name) for name in names if shutil.which(name)), None)
    if found is None and os.geteuid() == 0 and shutil.which("apt-get"):
        subprocess.run(["apt-get", "install", "-y", "chromium"], capture_output=True, timeout=900)
        found = shutil.which("chromium")
    if found is None:
        reason = "no chromium, and apt-get is not usable here to install it"
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    return found


def test_a_headless_browser_shows_the_page_without_network(demo_report, tmp_path):
    import matplotlib.image

    folder, _ = demo_report
    shot = tmp_path / "page.png"
    # every request beyond the file itself would go to a proxy that is not there
    result = subprocess.run([_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                             "--proxy-server=127.0.0.1:9", f"--user-data-dir={tmp_path / 'profile'}",
                             "--window-size=1300,2600", f"--screenshot={shot}", (folder / "index.html").as_uri()],
                            capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr[-2000:]
    assert_drawn_png(shot)
    pixels = matplotlib.image.imread(str(shot))[:, :, :3]
    # the embedded plot is drawn: matplotlib's first line colour (#1f77b4) over many pixels
    blue = np.all(np.abs(pixels - np.array([0x1F, 0x77, 0xB4]) / 255) < 0.06, axis=-1)
    assert blue.sum() > 1000
    # the tables' header cells (#eee) are drawn too
    grey = np.all(np.abs(pixels - 0xEE / 255) < 0.01, axis=-1)
    assert grey.sum() > 20000


HIL_TEST = """
def test_a_plant_left_alone_stays_safe(hil_plant):
    trace = hil_plant.run(0.3)
    trace.assert_never_running()

def test_without_the_fixture():
    assert True
"""


def test_pytest_html_holds_each_hil_tests_summary_and_plot(pytester):
    pytester.makepyfile(HIL_TEST)
    result = pytester.runpytest_subprocess("--html=report.html", "--self-contained-html", timeout=300)
    result.assert_outcomes(passed=2)
    page = (pytester.path / "report.html").read_text(encoding="utf-8")
    assert page.count("hil-summary") == 1   # the HIL test only
    data = json.loads(next(attrs["data-jsonblob"] for _, attrs in _Page(page).tags if "data-jsonblob" in attrs))
    extras = [e for test in data["tests"].values() for run in test for e in run.get("extras", [])]
    assert sorted(e["format_type"] for e in extras) == ["html", "image"]
    image = next(e["content"] for e in extras if e["format_type"] == "image")
    png = base64.b64decode(image.removeprefix("data:image/png;base64,"))
    assert png[:8] == PNG_SIGNATURE and len(png) > 20_000
    table = next(e["content"] for e in extras if e["format_type"] == "html")
    rows = {row[0]: row[1] for row in _Page(table).rows}
    assert int(rows["ticks"]) > 100 and rows["first_fail_safe_s"] == "-" and rows["latency_n"] == "0"


def test_junit_xml_holds_each_hil_tests_properties_and_plot(pytester):
    pytester.makepyfile(HIL_TEST)
    result = pytester.runpytest_subprocess("--junitxml=out/results.xml", "-o", "junit_logging=system-out",
                                           timeout=300)
    result.assert_outcomes(passed=2)
    cases = {case.get("name"): case for case in ET.parse(pytester.path / "out" / "results.xml").iter("testcase")}
    hil = {p.get("name"): p.get("value") for p in cases["test_a_plant_left_alone_stays_safe"].iter("property")}
    assert int(hil["hil.ticks"]) > 100 and hil["hil.first_fail_safe_s"] == "None"
    (plot,) = (pytester.path / "out" / "hil-attachments").glob("*test_a_plant_left_alone_stays_safe.png")
    assert hil["hil.plot"] == hil["attachment"] == str(plot)
    assert_drawn_png(plot)
    assert f"[[ATTACHMENT|{plot}]]" in cases["test_a_plant_left_alone_stays_safe"].find("system-out").text
    assert not list(cases["test_without_the_fixture"].iter("property"))
