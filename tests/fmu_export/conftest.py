"""The session's exported FMUs."""
from __future__ import annotations

import pytest
from fmu_export_harness import FmuStore


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> FmuStore:
    return FmuStore(tmp_path_factory.mktemp("exported-fmus"))
