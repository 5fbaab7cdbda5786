"""A soft-PLC with its servers: runtime + S7 + OPC UA, started and stopped together.

Used by ``cosim plc serve``, the test fixtures and the benchmark, so all of them start the
emulator the same way.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from plc_emulator.config import Clock, load_config
from plc_emulator.errors import PlcError
from plc_emulator.runtime import PlcRuntime
from plc_emulator.servers.opcua import OpcUaServer, Security
from plc_emulator.servers.s7 import PlcS7Server


@dataclass
class ServeOptions:
    """Where and how a soft-PLC listens."""

    s7: str | None = "127.0.0.1:1102"
    """HOST:PORT of the S7 server (port 0: any free port); None: no S7 server."""
    opcua: str | None = None
    """opc.tcp://HOST:PORT of the OPC UA server; None: no OPC UA server."""
    clock: Clock | None = None
    """Override the YAML's clock."""
    run: bool = True
    """Put the CPU in RUN at start."""
    security: Security = "auto"
    pki_dir: Path | None = None


def split_host_port(text: str, what: str = "--s7") -> tuple[str, int]:
    """``127.0.0.1:1102`` -> ("127.0.0.1", 1102), with a clear error."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise PlcError(f"{what} '{text}': write it as HOST:PORT, e.g. 127.0.0.1:1102")
    return host, int(port)


def opcua_users_from_env() -> dict[str, str]:
    """The one OPC UA user from COSIM_PLC_OPCUA_USER / COSIM_PLC_OPCUA_PASSWORD (if both are set)."""
    user, password = os.environ.get("COSIM_PLC_OPCUA_USER"), os.environ.get("COSIM_PLC_OPCUA_PASSWORD")
    return {user: password} if user and password else {}


class SoftPlc:
    """Runtime and servers of one PLC YAML; ``with SoftPlc(path, options) as plc: ...``."""

    def __init__(self, config_path: str | Path, options: ServeOptions | None = None):
        self.options = options or ServeOptions()
        config = load_config(config_path)
        if self.options.clock is not None:
            config.clock = self.options.clock
        self.runtime = PlcRuntime(config)
        self.s7: PlcS7Server | None = None
        self.opcua: OpcUaServer | None = None
        self.s7_address: tuple[str, int] | None = None
        self.opcua_endpoint: str | None = None

    def start(self) -> SoftPlc:
        """RUN (unless told not to), start the servers and, on the wall clock, the scan thread."""
        opts = self.options
        if opts.run:
            self.runtime.run()
        try:
            if opts.s7:
                host, port = split_host_port(opts.s7)
                self.s7 = PlcS7Server(self.runtime)
                self.s7_address = (host, self.s7.serve(host, port))
            if opts.opcua:
                self.opcua = OpcUaServer(
                    self.runtime,
                    opts.opcua,
                    security=opts.security,
                    users=opcua_users_from_env(),
                    pki_dir=opts.pki_dir,
                )
                self.opcua_endpoint = self.opcua.start()
            if self.runtime.clock == "realtime":
                self.runtime.start_realtime()
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Stop servers and scan thread; retentive memory is saved."""
        if self.opcua is not None:
            self.opcua.stop()
            self.opcua = None
        if self.s7 is not None:
            self.s7.stop()
            self.s7 = None
        self.runtime.close()

    def __enter__(self) -> SoftPlc:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
