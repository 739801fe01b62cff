"""pytest plugin of :mod:`hydrahil.testing`: the ``hil_plant`` fixture and its test reports.

Registered through the ``pytest11`` entry point, so installing hydrahil is enough for
tests to ask for ``hil_plant``; ``pytest_plugins = ["hydrahil.pytest_plugin"]`` in a
``conftest.py`` also works. The emulator is imported when a test first asks for the
fixture, not when pytest starts.

After a test that ran the fixture's plant, its summary (:meth:`~hydrahil.testing.Trace.summary`)
and plot go into the test report: with ``--html`` (pytest-html) as the test's extras, a
table and an embedded PNG; with ``--junitxml`` as ``hil.*`` properties of the test case
and the PNG as an attachment: a file in ``hil-attachments/`` beside the XML, named by the
``hil.plot`` and ``attachment`` properties and by an ``[[ATTACHMENT|path]]`` line in the
test's output (written into the XML with ``junit_logging = system-out``).
"""
from __future__ import annotations

import base64
import re
from collections.abc import Generator
from pathlib import Path
from typing import Any

import pytest

#: Folder beside the JUnit XML that holds the tests' plots.
ATTACHMENTS = "hil-attachments"


@pytest.fixture()
def hil_plant(request):
    """A :class:`~hydrahil.testing.PlantUnderTest` on a fresh in-process virtual channel."""
    from hydrahil.testing import PlantUnderTest

    with PlantUnderTest(channel=f"hil-{request.node.name}") as plant:
        yield plant


def _attachment_path(item: pytest.Item, xml_path: str) -> Path:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", item.nodeid).strip("_")
    return Path(xml_path).resolve().parent / ATTACHMENTS / f"{name}.png"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Generator[None, Any, None]:
    outcome = yield
    report = outcome.get_result()
    plant = getattr(item, "funcargs", {}).get("hil_plant")
    trace = getattr(plant, "last_trace", None)
    if report.when != "call" or trace is None:
        return
    from hydrahil.metrics.html_report import figure_png, summary_table

    config = item.config
    html_path, xml_path = config.getoption("htmlpath", None), config.getoption("xmlpath", None)
    if not html_path and not xml_path:
        return
    summary, png = trace.summary(), figure_png(trace.figure())
    if html_path:
        extras = config.pluginmanager.getplugin("html").extras
        report.extras = [*getattr(report, "extras", []),
                         extras.html(f"<h4>HIL summary</h4>{summary_table(summary, 'hil-summary')}"),
                         extras.png(base64.b64encode(png).decode("ascii"), "HIL plot")]
    if xml_path:
        path = _attachment_path(item, xml_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(png)
        item.user_properties += [(f"hil.{key}", value) for key, value in summary.items()]
        item.user_properties += [("hil.plot", str(path)), ("attachment", str(path))]
        # in the test's output (``junit_logging = system-out``): the form CI servers' attachment plugins read
        item.add_report_section("call", "stdout", f"[[ATTACHMENT|{path}]]\n")
