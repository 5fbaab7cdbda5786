"""Fixtures of the transport tests: the compiled lag FMU, and `cosim serve` in a subprocess."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from resources.lag_fmu import build_lag_fmu
from transport.served import Served, start_server


@pytest.fixture(scope="session")
def lag_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The compiled first-order-lag FMU (built once per test session with gcc)."""
    return build_lag_fmu(tmp_path_factory.mktemp("fmus"))


@pytest.fixture
def serve() -> Iterator:
    """``serve(yaml, endpoint, *flags) -> Served``; every server still running is killed afterwards."""
    started: list[Served] = []

    def _serve(yaml_path: Path, endpoint: str, *extra: str) -> Served:
        served = start_server(yaml_path, endpoint, *extra)
        started.append(served)
        return served

    yield _serve
    for served in started:
        if served.proc.poll() is None:
            served.proc.kill()
            served.proc.communicate(timeout=10)
