"""Bulk particle positions of a DEM FMU on zenoh, for a live view (not as FMI scalars).

Key expression ``cosim/<run>/<participant>/particles``; one sample per frame:

    header  "<4sHdI" = b"DEMP", version 1, simulation time (s), particle count N
    body    N x 3 float32 positions (m), row-major

float32 keeps a 20,000-particle frame at 240 kB (a view needs no more than 0.1 mm). The
session is peer mode with scouting off and connects to the endpoint it is given (the
viewer's or a router's), so nothing listens on a port unless the user asks for it.

A host that runs the DEM FMU with particles on must import zenoh BEFORE it loads any pythonfmu
FMU: with zenoh loaded after a pythonfmu binary, a process that opened a zenoh session aborts at
exit in about half the runs ("corrupted double-linked list" in zenoh's exit handler; measured
with the actuator FMU too, never with zenoh imported first). The FMU cannot do it itself.
"""

from __future__ import annotations

import atexit
import json
import struct
from typing import Any

import numpy as np

MAGIC = b"DEMP"
VERSION = 1
_HEADER = struct.Struct("<4sHdI")


def particles_key(run: str, participant: str) -> str:
    """``cosim/<run>/<participant>/particles``."""
    return f"cosim/{run}/{participant}/particles"


def encode_frame(time_s: float, positions: np.ndarray) -> bytes:
    """One frame: header and float32 positions (N x 3)."""
    pos = np.ascontiguousarray(positions, dtype=np.float32).reshape(-1, 3)
    return _HEADER.pack(MAGIC, VERSION, float(time_s), pos.shape[0]) + pos.tobytes()


def decode_frame(payload: bytes) -> tuple[float, np.ndarray]:
    """``(time_s, positions N x 3 float32)`` from a frame; ValueError if it is not one."""
    if len(payload) < _HEADER.size:
        raise ValueError(f"particle frame of {len(payload)} bytes is shorter than its header")
    magic, version, time_s, n = _HEADER.unpack_from(payload)
    if magic != MAGIC or version != VERSION:
        raise ValueError(f"not a particle frame (magic {magic!r}, version {version})")
    body = np.frombuffer(payload, dtype=np.float32, offset=_HEADER.size)
    if body.size != 3 * n:
        raise ValueError(f"particle frame announces {n} particles but carries {body.size // 3}")
    return time_s, body.reshape(n, 3)


def session_config(connect: list[str]) -> Any:
    """Peer mode, scouting off, listen nowhere, connect to ``connect``."""
    import zenoh

    config = {
        "mode": "peer",
        "listen": {"endpoints": []},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    return zenoh.Config.from_json5(json.dumps(config))


class ParticlePublisher:
    """Publishes particle frames at ``rate_hz`` of simulated time (0 = never)."""

    def __init__(self, run: str, participant: str, endpoint: str, rate_hz: float):
        if rate_hz < 0:
            raise ValueError(f"parameter 'particles_rate_hz' = {rate_hz}: must be >= 0 (0 switches it off)")
        self.key = particles_key(run, participant)
        self.endpoint = endpoint
        self.period_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self.next_t = 0.0
        self.frames = 0
        self._session: Any = None
        self._publisher: Any = None

    @property
    def enabled(self) -> bool:
        """Whether frames are published at all."""
        return self.period_s > 0

    def _open(self) -> None:
        import zenoh

        try:
            self._session = zenoh.open(session_config([self.endpoint] if self.endpoint else []))
            self._publisher = self._session.declare_publisher(self.key)
            atexit.register(self.close)  # an open session would keep the host process from exiting
        except zenoh.ZError as exc:
            raise RuntimeError(f"cannot publish particles on '{self.key}' via '{self.endpoint}': {exc}; "
                               "check parameter 'zenoh_endpoint' (tcp/HOST:PORT)") from exc

    def maybe_publish(self, time_s: float, positions_fn: Any) -> bool:
        """Publish a frame if one is due at ``time_s``; ``positions_fn()`` gives N x 3 (m)."""
        if not self.enabled or time_s < self.next_t - 1e-9 * max(1.0, time_s):
            return False
        if self._publisher is None:
            self._open()
        self._publisher.put(encode_frame(time_s, positions_fn()))
        self.frames += 1
        while self.next_t <= time_s + 1e-9 * max(1.0, time_s):
            self.next_t += self.period_s
        return True

    def close(self) -> None:
        """Undeclare the publisher and close the session (idempotent)."""
        atexit.unregister(self.close)
        if self._publisher is not None:
            self._publisher.undeclare()
            self._publisher = None
        if self._session is not None:
            self._session.close()
            self._session = None
