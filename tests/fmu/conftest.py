"""Fixtures of the FMU tests: our FMUs built once per session into a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding freshly built actuator FMUs (FMI 2.0 and 3.0)."""
    from fmu.build import build_fmu

    out = tmp_path_factory.mktemp("fmus")
    for name in ("actuator", "actuator3"):
        build_fmu(name, out_dir=out)
    return out


@pytest.fixture(scope="session")
def dem_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The DEM FMU, freshly built."""
    from fmu.build import build_fmu

    return build_fmu("dem", out_dir=tmp_path_factory.mktemp("dem_fmu"))


@pytest.fixture(scope="session")
def dem3_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The FMI 3.0 DEM FMU, freshly built."""
    from fmu.build import build_fmu

    return build_fmu("dem3", out_dir=tmp_path_factory.mktemp("dem3_fmu"))
