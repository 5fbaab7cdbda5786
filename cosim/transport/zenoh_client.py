"""A participant served by ``cosim serve`` in another process or on another host.

:class:`RemoteParticipant` implements the participant contract with zenoh queries on
``cosim/<run>/<participant>/<op>`` (ops and payloads: :mod:`cosim.transport.protocol`).
``set_inputs`` only buffers; ``start_step`` sends ONE query carrying the buffered inputs
and the step and returns at once; ``finish_step`` waits for the reply, which carries the
outputs, cached for ``get_outputs``. The master starts the steps of every participant
of a Jacobi group before it finishes any, so remote round trips overlap.

Two zenoh sessions reach the server: a low-latency one (``cosim.transport.session``) for
setup, set, step and terminate, whose messages must fit 64 KiB, and a normal one, opened at
the first ``describe`` / ``save_state`` / ``load_state``, for payloads of any size.

A server that has died makes zenoh close the reply channel without a reply; a silent one
(hung, stopped, or slower than ``transport.timeout_s``) makes the query time out. Both
become a ParticipantError naming the participant, the call and the endpoint.
"""

from __future__ import annotations

import logging
import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import zenoh

from cosim.errors import ParticipantError
from cosim.participant import Participant, Value, Variable
from cosim.transport import protocol
from cosim.transport.session import (
    DEFAULT_ENDPOINT,
    LOW_LATENCY_MAX_BYTES,
    TransportError,
    check_endpoint,
    check_key_chunk,
    key,
    open_session,
    zenoh_call,
)

log = logging.getLogger(__name__)

DEFAULT_TIMEOUT_S = 10.0
_MATCH_POLL_S = 0.005



class _TransportLike(Protocol):
    endpoint: str | None
    timeout_s: float


class _SpecLike(Protocol):
    """What RemoteParticipant reads of ``cosim.scenario.ParticipantSpec``."""

    name: str
    transport: _TransportLike


@dataclass
class _Transport:
    endpoint: str | None = DEFAULT_ENDPOINT
    timeout_s: float = DEFAULT_TIMEOUT_S


@dataclass
class _Spec:
    name: str
    transport: _Transport = field(default_factory=_Transport)


class RemoteParticipant(Participant):
    """The master's proxy of a participant served over zenoh (see the module docstring)."""

    def __init__(self, spec: _SpecLike, run_id: str, connect_timeout_s: float | None = None):
        """``connect_timeout_s``: how long to wait for the server at first contact (default
        ``transport.timeout_s``); `cosim validate` waits less than a run, which may start
        before its servers."""
        self.name = check_key_chunk(spec.name, "participant name")
        self.run_id = check_key_chunk(run_id, "run id")
        self.endpoint = spec.transport.endpoint or DEFAULT_ENDPOINT
        try:
            check_endpoint(self.endpoint)
        except TransportError as exc:
            raise ParticipantError(self.name, "connect", f"transport.endpoint: {exc}") from None
        self.timeout_s = float(spec.transport.timeout_s)
        if not self.timeout_s > 0:
            raise ParticipantError(self.name, "connect",
                                   f"transport.timeout_s must be > 0 s, not {self.timeout_s}")
        self.connect_timeout_s = self.timeout_s if connect_timeout_s is None else float(connect_timeout_s)
        self._session: zenoh.Session | None = None  # low latency: setup, set, step, terminate
        self._bulk: zenoh.Session | None = None  # normal: protocol.BULK_OPS, opened at their first use
        self._queriers: dict[str, zenoh.Querier] = {}
        self._connected = False
        self._description: dict[str, Any] | None = None
        self._inputs: dict[str, Value] = {}
        self._outputs: dict[str, Value] = {}
        self._pending: Any = None
        self._time: float | None = None
        self._set_up = False
        self._silent = False  # the last call got no reply: the server is dead or hung
        self._token: Any = None

    @classmethod
    def at(cls, name: str, endpoint: str = DEFAULT_ENDPOINT, run_id: str = "default",
           timeout_s: float = DEFAULT_TIMEOUT_S) -> RemoteParticipant:
        """A remote participant without a scenario spec (scripts, benchmarks, tests)."""
        return cls(_Spec(name, _Transport(endpoint, timeout_s)), run_id)

    # -- the participant contract ---------------------------------------------------------

    def variables(self) -> list[Variable]:
        return [protocol.variable_from_wire(v) for v in self._describe()["variables"]]

    @property
    def can_save_state(self) -> bool:
        return bool(self._describe()["can_save_state"])

    @property
    def direct_feedthrough(self) -> bool:
        """Whether an output of the served participant depends directly on an input."""
        return bool(self._describe().get("direct_feedthrough", False))

    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        self._time = start_time
        self._inputs, self._pending, self._silent = {}, None, False
        self._hold_token()
        self._outputs = self._query("setup", protocol.pack([start_time, dict(parameters), self.run_id]))
        self._set_up = True

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        self._inputs.update(values)

    def start_step(self, t: float, dt: float) -> None:
        if self._pending is not None:
            raise ParticipantError(self.name, "start_step",
                                   "a step is already under way: call finish_step first", t)
        self._time = t
        payload = protocol.pack([t, dt, self._inputs])
        self._inputs = {}  # the server's participant holds them from now on
        self._pending = (self._send("step", payload), t + dt)

    def finish_step(self) -> None:
        if self._pending is None:
            raise ParticipantError(self.name, "finish_step",
                                   "no step under way: call start_step first", self._time)
        replies, t_end = self._pending
        self._pending = None
        self._outputs = self._collect("step", replies)
        self._time = t_end

    def step(self, t: float, dt: float) -> None:
        self.start_step(t, dt)
        self.finish_step()

    def get_outputs(self) -> dict[str, Value]:
        if self._inputs and self._set_up:
            # Inputs set but not yet stepped: an output may depend on them directly.
            self._outputs = self._query("set", protocol.pack(self._inputs))
            self._inputs = {}
        return dict(self._outputs)

    def save_state(self) -> bytes:
        return self._query("save_state")

    def load_state(self, state: bytes) -> None:
        self._outputs = self._query("load_state", protocol.pack(state))

    def terminate(self) -> None:
        """Terminate the served participant (the server keeps running) and close the session."""
        try:
            if self._set_up and self._session is not None and not self._silent:
                self._set_up = False
                self._pending = None  # a step still in flight (its failure ended the run): drop it
                self._query("terminate")
        except ParticipantError as exc:
            if not self._silent:
                raise
            log.warning("%s", exc)  # the server is gone: nothing left to release there
        finally:
            self._set_up = False
            self.close()

    def _hold_token(self) -> None:
        """Tell the server we are using the participant, until terminate or until we die."""
        self._connect()
        if self._token is None:
            session, token_key = self._session, key(self.run_id, self.name, protocol.MASTER_TOKEN)
            self._token = zenoh_call(lambda: session.liveliness().declare_token(token_key),
                                     what="declaring the liveliness token", participant=self.name,
                                     call="setup")

    def close(self) -> None:
        """Close the zenoh sessions (idempotent)."""
        sessions = [self._session, self._bulk]
        self._session = self._bulk = None
        self._token = None  # closing the session withdraws it
        self._queriers.clear()
        self._connected = False
        for session in sessions:
            if session is not None:
                zenoh_call(session.close, what="closing the zenoh session",
                           participant=self.name, call="terminate")

    # -- zenoh ------------------------------------------------------------------------------

    def _describe(self) -> dict[str, Any]:
        if self._description is None:
            self._description = self._query("describe")
        return self._description

    def _open(self, low_latency: bool) -> zenoh.Session:
        try:
            return open_session(connect=[self.endpoint], low_latency=low_latency)
        except TransportError as exc:
            raise ParticipantError(self.name, "connect", str(exc)) from None

    def _declare(self, session: zenoh.Session, ops: tuple[str, ...]) -> None:
        """Queriers of ``ops`` on ``session``; wait (up to connect_timeout_s) until the server is seen."""
        for op in ops:
            self._queriers[op] = zenoh_call(
                lambda op=op: session.declare_querier(
                    key(self.run_id, self.name, op),
                    consolidation=zenoh.ConsolidationMode.NONE,
                    timeout=self.timeout_s,
                ),
                what="declaring a querier", participant=self.name, call="connect",
            )
        probe = self._queriers[ops[0]]
        deadline = _time.monotonic() + self.connect_timeout_s
        while not zenoh_call(lambda: probe.matching_status.matching, what="matching", participant=self.name):
            if _time.monotonic() > deadline:
                raise ParticipantError(
                    self.name, "connect",
                    f"nothing serves {key(self.run_id, self.name, '*')} at {self.endpoint} after "
                    f"{self.connect_timeout_s:g} s: start it there with `cosim serve PARTICIPANT.yaml "
                    f"--endpoint {self.endpoint}` (and check the participant's name)",
                )
            _time.sleep(_MATCH_POLL_S)

    def _connect(self) -> None:
        """The low-latency session of the per-step ops (see :data:`protocol.BULK_OPS` for the others)."""
        if self._connected:
            return
        if self._session is None:
            self._session = self._open(low_latency=True)
        self._declare(self._session, tuple(op for op in protocol.OPS if op not in protocol.BULK_OPS))
        self._connected = True

    def _connect_bulk(self) -> None:
        """The normal session of the ops whose payloads may not fit a low-latency batch."""
        if self._bulk is None:
            self._bulk = self._open(low_latency=False)
            self._declare(self._bulk, protocol.BULK_OPS)

    def _send(self, op: str, payload: bytes | None) -> Any:
        if op in protocol.BULK_OPS:
            self._connect_bulk()
        else:
            self._connect()
            if payload is not None and len(payload) > LOW_LATENCY_MAX_BYTES:
                raise ParticipantError(
                    self.name, op, f"its inputs take {len(payload)} bytes, more than the "
                    f"{LOW_LATENCY_MAX_BYTES} a step's message may carry over zenoh's low-latency link; "
                    "pass big data another way (a file, a zenoh topic of its own)", self._time)
        querier = self._queriers[op]
        return zenoh_call(lambda: querier.get(payload=payload), what=f"query {op}",
                          participant=self.name, call=op, time=self._time)

    def _collect(self, op: str, replies: Any) -> Any:
        # zenoh closes the channel without a reply when no queryable answers (the server is gone).
        self._silent = True  # until a reply proves otherwise
        reply = zenoh_call(replies.recv, what=f"reply to {op}", participant=self.name, call=op,
                           time=self._time, detail=f"no reply from the server at {self.endpoint}: it "
                           "stopped or died (is `cosim serve` still running there?)")
        sample = reply.ok
        if sample is not None:
            self._silent = False
            return protocol.unpack(sample.payload.to_bytes())
        err = protocol.error_from_payload(reply.err.payload.to_bytes())
        self._silent = err["type"] == "zenoh" and err["detail"].lower() == "timeout"
        if self._silent:
            raise ParticipantError(
                self.name, op,
                f"no reply from the server at {self.endpoint} within timeout_s={self.timeout_s:g} s: "
                f"it is hung or stopped, or the call needs longer (raise transport.timeout_s)", self._time,
            )
        remote_time = err.get("time")
        raise ParticipantError(
            self.name, err.get("call") or op, f"{err['detail']} (served at {self.endpoint})",
            self._time if remote_time is None else remote_time,
        )

    def _query(self, op: str, payload: bytes | None = None) -> Any:
        return self._collect(op, self._send(op, payload))


class OutputsWatcher:
    """Live outputs of served participants, for dashboards and recorders outside the master.

    Calls ``on_outputs(participant, t_s, outputs)`` for every step a server publishes on
    ``cosim/<run>/<participant>/outputs`` (``run`` and ``participant`` may be ``*``), in a
    zenoh thread. Publishing never waits for watchers: a slow one misses samples.
    """

    def __init__(self, endpoint: str, on_outputs: Callable[[str, float, dict[str, Value]], None], *,
                 run: str = "*", participant: str = "*"):
        self._session = open_session(connect=[endpoint])
        session = self._session
        key_expr = key(run, participant, protocol.OUTPUTS_OP)

        def deliver(sample: zenoh.Sample) -> None:
            t, outputs = protocol.unpack(sample.payload.to_bytes())
            on_outputs(str(sample.key_expr).split("/")[2], t, outputs)

        self._subscriber = zenoh_call(lambda: session.declare_subscriber(key_expr, deliver),
                                      what=f"subscribing to {key_expr} at {endpoint}")

    def close(self) -> None:
        """Stop watching (idempotent)."""
        session, self._session = self._session, None
        if session is not None:
            zenoh_call(session.close, what="closing the zenoh session")

    def __enter__(self) -> OutputsWatcher:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
