"""pytest plugin of :mod:`hydrahil.testing`: the ``hil_plant`` fixture.

Registered through the ``pytest11`` entry point, so installing hydrahil is enough for
tests to ask for ``hil_plant``; ``pytest_plugins = ["hydrahil.pytest_plugin"]`` in a
``conftest.py`` also works. The emulator is imported when a test first asks for the
fixture, not when pytest starts.
"""
from __future__ import annotations

import pytest


@pytest.fixture()
def hil_plant(request):
    """A :class:`~hydrahil.testing.PlantUnderTest` on a fresh in-process virtual channel."""
    from hydrahil.testing import PlantUnderTest

    with PlantUnderTest(channel=f"hil-{request.node.name}") as plant:
        yield plant
