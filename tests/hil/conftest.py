"""HIL fixtures: the PLC address comes from COSIM_PLC_S7 (HOST:PORT) / COSIM_PLC_OPCUA (opc.tcp://...).

Without them the fixture starts the soft-PLC emulator with the PSM program on the wall clock
(clock: realtime), on free loopback ports, so ``make test`` runs these scripts too.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from hil.hil_support import PSM_YAML, TagClient

from plc_emulator.host import ServeOptions, SoftPlc, split_host_port


@pytest.fixture(scope="module")
def emulator() -> Iterator[SoftPlc]:
    """The PSM soft-PLC on the wall clock, S7 and OPC UA on free loopback ports (started on demand)."""
    with SoftPlc(
        PSM_YAML, ServeOptions(s7="127.0.0.1:0", opcua="opc.tcp://127.0.0.1:0", clock="realtime")
    ) as plc:
        yield plc


@pytest.fixture(scope="module")
def plc_address(request: pytest.FixtureRequest) -> tuple[str, int]:
    """(host, port) of the S7 server under test: COSIM_PLC_S7, or the emulator's."""
    given = os.environ.get("COSIM_PLC_S7")
    if given:
        return split_host_port(given, "COSIM_PLC_S7")
    return request.getfixturevalue("emulator").s7_address


@pytest.fixture(scope="module")
def opcua_endpoint(request: pytest.FixtureRequest) -> str:
    """opc.tcp:// URL of the OPC UA server under test: COSIM_PLC_OPCUA, or the emulator's."""
    return os.environ.get("COSIM_PLC_OPCUA") or request.getfixturevalue("emulator").opcua_endpoint


@pytest.fixture
def psm(plc_address: tuple[str, int]) -> Iterator[TagClient]:
    """A tag client with unit 1 enabled in manual mode, E-stop released and faults reset."""
    client = TagClient(*plc_address)
    client.write("estop_ok", True)
    client.write("unit1.auto", False)
    client.write("unit1.enable", True)
    client.write("unit1.slide_sp", client.read("unit1.slide_cmd"))
    client.write("unit1.tilt_sp", client.read("unit1.tilt_cmd"))
    client.write("unit1.lift_sp", client.read("unit1.lift_cmd"))
    client.pulse("unit1.reset")
    client.wait_for(lambda: client.read("unit1.fault") == 0 and not client.read("unit1.status") & 0b100, 5.0)
    yield client
    client.write("estop_ok", True)
    client.close()
