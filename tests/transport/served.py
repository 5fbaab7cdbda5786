"""Helpers of the transport tests: `cosim serve` in a subprocess, participant files."""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from cosim.transport.cli import READY_PREFIX
from cosim.transport.zenoh_server import ParticipantServer

HERE = Path(__file__).resolve().parent
LAG_PARTICIPANT = HERE / "lag_participant.py"
LAGS = {"a": {"K": 2.0, "T": 0.25}, "b": {"K": -0.5, "T": 0.1}, "c": {"K": 1.5, "T": 0.05}}
"""Gain and time constant of the lag participants a, b, c of the fan-out and group tests."""


def loopback_endpoint() -> str:
    """A zenoh endpoint on a free loopback port."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


class CountingServer(ParticipantServer):
    """A ParticipantServer that counts the step messages it takes (on its own key: ``own``; the
    fan-out key: ``fanned``) and the step replies it sends (``replies``)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.own = self.fanned = self.replies = 0

    def _on_step(self, sample):
        self.own += 1
        super()._on_step(sample)

    def _on_fanout_step(self, sample):
        self.fanned += 1
        super()._on_fanout_step(sample)

    def publish_reply(self, run, out, reply):
        self.replies += 1
        super().publish_reply(run, out, reply)


@dataclass
class Served:
    """A `cosim serve` subprocess and what it printed."""

    proc: subprocess.Popen
    endpoint: str
    lines: list[str] = field(default_factory=list)

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 20.0) -> int:
        """Send ``sig`` and wait for the exit code; the rest of stdout goes to ``lines``."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        out, _ = self.proc.communicate(timeout=timeout_s)
        self.lines += out.splitlines()
        return self.proc.returncode


def serve_command(yaml_path: Path, endpoint: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", "serve", str(yaml_path), "--endpoint", endpoint, *extra]


def start_server(yaml_path: Path, endpoint: str, *extra: str, ready_timeout_s: float = 60.0) -> Served:
    """Start `cosim serve` and return once it printed its ready line (or fail with its stderr)."""
    proc = subprocess.Popen(serve_command(yaml_path, endpoint, *extra), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    served = Served(proc, endpoint)
    deadline = time.monotonic() + ready_timeout_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        if ready:
            line = proc.stdout.readline()
            if line:
                served.lines.append(line.rstrip("\n"))
                if line.startswith(READY_PREFIX):
                    return served
        if proc.poll() is not None:
            break
    proc.kill()
    out, _ = proc.communicate(timeout=10)
    raise AssertionError(f"cosim serve did not get ready: {served.lines} {out}")


def write_yaml(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def lag_python_yaml(tmp_path: Path, name: str = "lag", **options: float) -> Path:
    """A `kind: python` participant file serving tests/transport/lag_participant.py."""
    return write_yaml(tmp_path / f"{name}.yaml", {
        "name": name, "kind": "python", "source": f"{LAG_PARTICIPANT}:make_lag", "options": options,
    })


def lag_fmu_yaml(tmp_path: Path, fmu: Path, name: str = "lag", **parameters: float) -> Path:
    """A `kind: fmu` participant file serving the compiled lag FMU."""
    return write_yaml(tmp_path / f"{name}.yaml", {
        "name": name, "kind": "fmu", "source": str(fmu), "parameters": parameters,
    })
