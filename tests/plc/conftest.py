"""Fixtures of the soft-PLC tests (the helpers live in plc_support.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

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


@pytest.fixture(scope="session")
def grid_plc(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SoftPlc]:
    """The grid task with S7 and OPC UA on free loopback ports (one per session: OPC UA starts slowly)."""
    pki = tmp_path_factory.mktemp("pki")
    with SoftPlc(
        GRID_YAML, ServeOptions(s7="127.0.0.1:0", opcua="opc.tcp://127.0.0.1:0", pki_dir=pki)
    ) as plc:
        yield plc


@pytest.fixture(scope="session")
def client_certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two self-signed OPC UA client certificates, ``ours`` and ``other`` (.der + .pem), made once."""
    import asyncio
    import socket

    from asyncua.crypto.cert_gen import setup_self_signed_certificate
    from cryptography.x509.oid import ExtendedKeyUsageOID

    folder = tmp_path_factory.mktemp("client_certs")

    async def make(name: str) -> None:
        await setup_self_signed_certificate(
            folder / f"{name}.pem",
            folder / f"{name}.der",
            f"urn:dem-cosim:test-client:{name}",
            socket.gethostname(),
            [ExtendedKeyUsageOID.CLIENT_AUTH],
            {"commonName": name},
        )

    for name in ("ours", "other"):
        asyncio.run(make(name))
    return folder
