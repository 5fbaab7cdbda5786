"""Zenoh sessions with the project's defaults, key expressions, and the one zenoh checker.

Defaults (DESIGN.md, issue 2): mode peer, multicast and gossip scouting off, and
loopback only: a server listens on the endpoint it is given, a client listens on
nothing and connects to the server's endpoint. Binding beyond 127.0.0.1 happens only
when the user passes such an endpoint explicitly.

Every zenoh call of the transport goes through :func:`zenoh_call` (STYLE.md rule 4),
which turns a ``zenoh.ZError`` into our own error naming what failed.

``low_latency``: zenoh's low-latency unicast transport (``transport.unicast.lowlatency``,
QoS off), which writes a message from the calling thread instead of handing it to a
batching thread: a bare get round trip between two processes took 60-64 us with it
against 69-105 us without (load 11-13 on 2 cores), two concurrent ones 148-163 against
180-217 us. It does not fragment, so a message must fit one batch (64 KiB); a link
between a low-latency and a normal session falls back to the normal transport, so a
server can be low-latency and still serve big payloads to a normal session.

zenoh's runtimes (:func:`use_runtime`): zenoh runs its work on five tokio runtimes (app, acc,
tx, rx, net) with worker threads of their own, and a step hops between them. zenoh reads their
parameters from its variable ``ZENOH_RUNTIME`` (RON) once per process, when its first session
opens. ``cosim serve`` sets it to :data:`RUNTIME`: every runtime but tx handed to rx's two
workers. A step runs in one of them, and the keep-alives stay on tx, so a step longer than
zenoh's lease (10 s) keeps the link. Tried and refused: tx handed over too (one worker or two:
as fast, but the link of a 12 s step was closed: ``test_a_step_longer_than_the_zenoh_lease_keeps
_the_link`` failed in 7 of 11 runs); the same runtimes in a master's process (one worker, or this
one): a process that is a master and serves participants too, as tests and library users do,
then sometimes stepped them one after the other (``test_two_remotes_overlap_their_round_trips``
failed in 2 of 3 runs with this one), so a master keeps zenoh's own. Measured by
``benchmarks/zenoh_knobs.py`` (settings taking turns, medians; docs/transport.md, "Overhead over
zenoh"): against zenoh's own runtimes our two-remote step 243-332 against 305-423 us, the one-remote
step 114-158 against 106-176, the bare get 124-135 against 133-184 (three runs, load 2.7-5): the
bare references gain as much, so the goal's ratios stay where they were. A ``ZENOH_RUNTIME``
the user sets wins; ``COSIM_ZENOH_RUNTIME=zenoh`` keeps zenoh's own runtimes in ``cosim serve``
too; a value zenoh cannot read is an error naming the variable.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from typing import TypeVar

import zenoh

from cosim.errors import CosimError, ParticipantError

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
_LOOPBACK_HOSTS = {"127.0.0.1", "localhost", "[::1]"}
_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|unixsock-stream)/(.+)$")
# A client retries connecting quickly, so a server started a moment after the master is found.
_CONNECT_RETRY = {"period_init_ms": 50, "period_max_ms": 1000, "period_increase_factor": 2}

T = TypeVar("T")

RUNTIME_ENV = "ZENOH_RUNTIME"
"""zenoh's own variable: its runtimes' parameters in RON, read when its first session opens."""
COSIM_RUNTIME_ENV = "COSIM_ZENOH_RUNTIME"
"""``zenoh``: ``cosim serve`` gives zenoh no ZENOH_RUNTIME of ours (its own runtimes)."""
RUNTIME = "(rx: (worker_threads: 2), acc: (handover: rx), net: (handover: rx), app: (handover: rx))"
"""The zenoh of ``cosim serve``: every runtime but tx (the keep-alives) on rx's two workers."""


class TransportError(CosimError):
    """A zenoh session could not be opened or used (outside any one participant's call)."""


def check_endpoint(endpoint: str, *, allow_remote: bool = True) -> str:
    """Return ``endpoint`` if it looks like a zenoh locator (``tcp/HOST:PORT``), else raise."""
    match = _ENDPOINT_RE.match(endpoint or "")
    if match is None or (match.group(1) != "unixsock-stream" and ":" not in match.group(2)):
        raise TransportError(
            f"endpoint '{endpoint}' is not a zenoh locator: write it as tcp/HOST:PORT, "
            f"e.g. {DEFAULT_ENDPOINT}"
        )
    if not allow_remote and not is_loopback(endpoint):
        raise TransportError(f"endpoint '{endpoint}' is not on loopback (127.0.0.1)")
    return endpoint


def is_loopback(endpoint: str) -> bool:
    """Whether a ``tcp/HOST:PORT`` endpoint binds or connects on the loopback interface only."""
    match = _ENDPOINT_RE.match(endpoint)
    if match is None:
        return False
    if match.group(1) == "unixsock-stream":
        return True
    host = match.group(2).rsplit(":", 1)[0]
    return host in _LOOPBACK_HOSTS


LOW_LATENCY_MAX_BYTES = 65_000
"""Largest message (payload plus a few hundred bytes of headers) a low-latency link carries."""


def session_config(*, listen: list[str] | None = None, connect: list[str] | None = None,
                   low_latency: bool = False) -> zenoh.Config:
    """A peer-mode config with scouting off, listening and connecting exactly where told.

    Zenoh's own default for a peer is to listen on every interface (``tcp/[::]:0``);
    an empty ``listen`` here really means "listen nowhere". ``low_latency``: see the module
    docstring.
    """
    config = {
        "mode": "peer",
        "listen": {"endpoints": list(listen or [])},
        "connect": {"endpoints": list(connect or []), "retry": _CONNECT_RETRY},
        # delay 0: without it, opening waits up to 500 ms for scouting that is switched off anyway.
        "scouting": {"delay": 0, "multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    if low_latency:
        config["transport"] = {"unicast": {"lowlatency": True, "qos": {"enabled": False}}}
    return zenoh_call(lambda: zenoh.Config.from_json5(json.dumps(config)), what="building the zenoh config")


def use_runtime() -> str | None:
    """Give this process's zenoh :data:`RUNTIME` (``cosim serve`` calls it before its first session;
    see the module docstring) unless ``ZENOH_RUNTIME`` is set or ``COSIM_ZENOH_RUNTIME=zenoh``;
    returns the ``ZENOH_RUNTIME`` in force (None: zenoh's own)."""
    choice = os.environ.get(COSIM_RUNTIME_ENV, "").strip()
    if choice not in ("", "zenoh"):
        raise TransportError(f"{COSIM_RUNTIME_ENV}={choice!r}: leave it unset (our runtimes) or set it to "
                             f"'zenoh' (zenoh's own); to give your own, set {RUNTIME_ENV}")
    if choice != "zenoh" and RUNTIME_ENV not in os.environ:
        os.environ[RUNTIME_ENV] = RUNTIME
    return os.environ.get(RUNTIME_ENV)


def open_session(*, listen: list[str] | None = None, connect: list[str] | None = None,
                 low_latency: bool = False) -> zenoh.Session:
    """Open a zenoh session with :func:`session_config`; a failure names the endpoints."""
    for endpoint in [*(listen or []), *(connect or [])]:
        check_endpoint(endpoint)
    config = session_config(listen=listen, connect=connect, low_latency=low_latency)
    where = ", ".join([*(f"listen {e}" for e in listen or []), *(f"connect {e}" for e in connect or [])])
    hint = " (is the port already in use? choose another with --endpoint)" if listen else ""
    try:
        return zenoh_call(lambda: zenoh.open(config), what=f"opening a zenoh session ({where}){hint}")
    except BaseException as exc:  # noqa: BLE001 - zenoh panics (a BaseException) on a bad ZENOH_RUNTIME
        if type(exc).__name__ != "PanicException":
            raise
        raise TransportError(
            f"opening a zenoh session ({where}) failed: zenoh panicked: {exc}; if it names its runtime "
            f"parameters, check {RUNTIME_ENV}={os.environ.get(RUNTIME_ENV)!r} (RON, e.g. {RUNTIME}) "
            f"or unset it") from None


def key(run: str, participant: str, op: str) -> str:
    """The key expression ``cosim/<run>/<participant>/<op>``."""
    return f"cosim/{run}/{participant}/{op}"


def run_key(run: str, op: str) -> str:
    """The key expression ``cosim/<run>/<op>`` of what concerns every participant of a run (the
    fan-out step ``cosim/<run>/step/in``: one chunk fewer than a participant's step keys, and no
    participant op is called ``in``, so it matches no participant's key)."""
    return f"cosim/{run}/{op}"


def check_key_chunk(value: str, what: str) -> str:
    """A run id or participant name must be one non-empty key chunk (no '/', '*', '$', '?', '#')."""
    if not value or any(c in value for c in "/*$?#") or value != value.strip():
        raise TransportError(
            f"{what} '{value}' cannot be part of a zenoh key expression: use letters, digits, '-', '_' or '.'"
        )
    return value


def zenoh_call(fn: Callable[[], T], *, what: str, participant: str | None = None,
               call: str | None = None, time: float | None = None, detail: str | None = None) -> T:
    """Run one zenoh call; a ``zenoh.ZError`` becomes a ParticipantError (for a participant's
    call) or a TransportError naming ``what`` failed. ``detail`` replaces zenoh's own words
    where we know better what the failure means."""
    try:
        return fn()
    except zenoh.ZError as exc:
        if participant is not None:
            raise ParticipantError(participant, call or what, detail or f"zenoh: {exc}", time) from None
        raise TransportError(f"{what} failed: {detail or f'zenoh: {exc}'}") from None

