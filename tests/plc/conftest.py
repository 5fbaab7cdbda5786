"""Fixtures of the soft-PLC tests (the helpers live in plc_support.py)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from plc.plc_support import GRID_YAML, PSM_YAML, counter_runtime

from plc_emulator.config import load_config
from plc_emulator.host import ServeOptions, SoftPlc
from plc_emulator.runtime import PlcRuntime


@pytest.fixture
def counter() -> PlcRuntime:
    """A Counter runtime in RUN."""
    rt = counter_runtime()
    rt.run()
    return rt


@pytest.fixture
def psm() -> PlcRuntime:
    """The PSM program in RUN on the virtual clock."""
    rt = PlcRuntime(load_config(PSM_YAML))
    rt.run()
    return rt


@pytest.fixture(scope="module")
def grid_plc(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SoftPlc]:
    """The grid task with S7 and OPC UA on free loopback ports (module scope: OPC UA starts slowly)."""
    pki = tmp_path_factory.mktemp("pki")
    with SoftPlc(
        GRID_YAML, ServeOptions(s7="127.0.0.1:0", opcua="opc.tcp://127.0.0.1:0", pki_dir=pki)
    ) as plc:
        yield plc
