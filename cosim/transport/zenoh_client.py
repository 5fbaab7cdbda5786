"""A participant served by ``cosim serve`` in another process or on another host.

:class:`RemoteParticipant` implements the participant contract with zenoh queries on
``cosim/<run>/<participant>/<op>`` (ops and payloads: :mod:`cosim.transport.protocol`).
``set_inputs`` only buffers; ``start_step`` publishes ONE request carrying the buffered
inputs and the step (``.../step/in``) and returns at once; ``finish_step`` waits for the
reply on ``.../step/out``, which carries the outputs, cached for ``get_outputs``. The master
starts the steps of every participant of a Jacobi group before it finishes any, so remote
round trips overlap. The other ops are zenoh queries. A master with several remote
participants puts them in one :class:`cosim.transport.fanout.StepFanout`: they share one
low-latency session, and the steps that start together go out as ONE publication. A server
of several participants (``cosim serve a.yaml b.yaml``, one endpoint) answers such a step once,
on the key of the first of them: that member hands the others their replies, and a member
finished before it first takes that reply (``_take_reply``).

A step is a pair of publications, not a query, because a query costs more than the round trip
itself: zenoh starts a timeout task on its timer thread for every query and answers it with
two messages (the reply, then a final): about eight thread wake-ups in this process per
round trip against four for a publication pair, whose round trip is about half (the figures:
README, transport). The reply is read from the subscriber's channel by the master's own thread
(no callback, no hop to a Python thread). The timeout of a step is kept by a watchdog thread
that looks every ``transport.timeout_s`` / 4 (0.5 s at most) and, past the deadline,
publishes a "timeout" marker to the master's own subscriber; a server that vanishes (its
subscriber undeclared, its link closed) makes a matching listener publish a "gone" marker the
same way.

Two zenoh sessions reach the server: a low-latency one (``cosim.transport.session``) for
setup, set, step and terminate, whose messages must fit 64 KiB, and a normal one, opened at
the first ``describe`` / ``save_state`` / ``load_state``, for payloads of any size.

A server that has died makes zenoh close a query's reply channel without a reply (and a
step's publisher stop matching); a silent one (hung, stopped, or slower than
``transport.timeout_s``) makes the query or step time out. Both become a ParticipantError
naming the participant, the call and the endpoint.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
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
_WATCH_MAX_S = 0.5  # s, the longest a watchdog sleeps between looks at a pending step
_TIMEOUT, _GONE = "timeout", "gone"  # markers the master publishes to its own step subscriber
SPIN_ENV = "COSIM_ZENOH_SPIN_US"
"""Environment variable: how long (us) a master polls for a step's reply before it blocks
(default 0: it blocks at once; README, transport, for what polling cost and gained here)."""


def spin_s_from_env() -> float:
    """The reply poll of :data:`SPIN_ENV` in seconds; a bad value is an error naming the variable."""
    text = os.environ.get(SPIN_ENV, "").strip()
    try:
        spin_us = float(text) if text else 0.0
    except ValueError:
        spin_us = -1.0
    if not 0.0 <= spin_us <= 10_000.0:
        raise TransportError(f"{SPIN_ENV}={text!r}: give the microseconds to poll for a step's reply "
                             "before blocking, 0 (the default) to 10000")
    return spin_us * 1e-6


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
        self._step_pub: zenoh.Publisher | None = None
        self._step_sub: Any = None  # the channel of the step replies
        self._step_matching: Any = None
        self._served = False  # the step publisher matches the server's subscriber
        self._seq = 0
        self._deadline: tuple[int, float] | None = None  # step waited for, when it times out (monotonic s)
        self._watchdog: _Watchdog | None = None
        self._connected = False
        self._description: dict[str, Any] | None = None
        self._inputs: dict[str, Value] = {}
        self._outputs: dict[str, Value] = {}
        self._pending: Any = None
        self._time: float | None = None
        self._set_up = False
        self._silent = False  # the last call got no reply: the server is dead or hung
        self._token: Any = None
        self._link: Any = None  # a StepFanout whose session this one shares, or None
        self._slot: int | None = None  # its index in the link's fan-out layout
        self._carrier: RemoteParticipant | None = None  # whose reply carries this one's (co-served)
        self._early: tuple[int, bool, Any] | None = None  # (seq, ok, result) that came with a sibling's
        self.spin_s = spin_s_from_env()  # s, how long finish_step polls before it blocks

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
        self._inputs, self._pending, self._silent, self._early = {}, None, False, None
        self._hold_token()
        self._outputs = self._query("setup", protocol.pack([start_time, dict(parameters), self.run_id,
                                                            self._slot]))
        self._set_up = True

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        self._inputs.update(values)

    def start_step(self, t: float, dt: float) -> None:
        self._ready_to_step(t)
        seq = self._next_seq()
        payload = protocol.pack([seq, t, dt, self._inputs])
        if len(payload) > LOW_LATENCY_MAX_BYTES:
            raise self._too_big("step", payload)
        publisher = self._step_pub
        zenoh_call(lambda: publisher.put(payload), what="publishing a step", participant=self.name,
                   call="step", time=t)
        self._sent(seq, t, dt)

    def _ready_to_step(self, t: float) -> None:
        """Refuse a step while one is under way or the server is gone; connect at the first."""
        if self._pending is not None:
            raise ParticipantError(self.name, "start_step",
                                   "a step is already under way: call finish_step first", t)
        self._time = t
        self._connect()
        if not self._served:
            raise self._gone("step")

    def _next_seq(self) -> int:
        """The next step number: the link's, shared by its members, so a fan-out step has one."""
        if self._link is not None:
            return self._link.next_seq()
        self._seq += 1
        return self._seq

    def _sent(self, seq: int, t: float, dt: float) -> None:
        """Step ``seq`` is out: its reply is awaited from now on."""
        self._inputs = {}  # the server's participant holds them from now on
        self._seq = seq
        self._deadline = (seq, _time.monotonic() + self.timeout_s)
        self._pending = (seq, t + dt)
        self._carrier = self  # a fan-out step may name a co-served sibling instead (StepFanout.start)

    def finish_step(self) -> None:
        if self._pending is None:
            raise ParticipantError(self.name, "finish_step",
                                   "no step under way: call start_step first", self._time)
        seq, t_end = self._pending
        self._pending = None
        try:
            carrier = self._carrier
            if carrier is not self and carrier is not None and self._early is None:
                carrier._take_reply(seq)  # a server of several replies once, on its first's key
            self._outputs = self._receive_step(seq)
        finally:
            self._deadline = None
        self._time = t_end

    def _take_reply(self, seq: int) -> None:
        """Receive the reply to step ``seq`` now, for this member's own ``finish_step`` later: a
        co-served sibling's reply rides on it (cosim.transport.server_group)."""
        if self._early is None and self._pending is not None and self._pending[0] == seq:
            self._early = (seq, True, self._receive_step(seq))

    def _receive_step(self, seq: int) -> dict[str, Value]:
        """Wait for the reply to step ``seq``; older replies (of steps that timed out) are dropped.
        A reply of a server of several participants also carries its siblings' (handed to them)."""
        early, self._early = self._early, None
        if early is not None and early[0] == seq:
            self._silent = False
            if early[1]:
                return early[2]
            raise self._remote_error("step", early[2])
        channel, spin_s = self._step_sub, self.spin_s
        self._silent = True  # until a reply proves otherwise
        while True:
            sample = None
            if spin_s > 0:  # poll first: a thread that has not slept need not be woken
                end = _time.perf_counter() + spin_s
                while sample is None and _time.perf_counter() < end:
                    sample = channel.try_recv()
            if sample is None:
                sample = channel.recv()
            got, ok, result, *others = protocol.unpack(sample.payload.to_bytes())
            if ok is None:  # a marker of our own
                if result == _GONE and not self._served:
                    raise self._gone("step")
                if result == _TIMEOUT and got == seq:
                    raise self._timed_out("step")
            elif got == seq:
                self._silent = False
                if others and self._link is not None:
                    self._link.deliver(seq, others[0])
                if ok:
                    return result
                raise self._remote_error("step", result)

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
        """Close the zenoh sessions (idempotent); a session shared through a link is left to
        the link, which closes it when its last member leaves."""
        if self._watchdog is not None:
            self._watchdog.stop()
            self._watchdog = None
        shared = self._link is not None and self._session is not None
        if shared:  # withdraw what is ours from the shared session, then leave it
            declared = [self._token, self._step_matching, self._step_pub, self._step_sub,
                        *self._queriers.values()]
            for entity in declared:
                if entity is not None:
                    with contextlib.suppress(zenoh.ZError):  # the link's session closed meanwhile
                        entity.undeclare()
            self._link.release(self)
        sessions = [self._bulk] if shared else [self._session, self._bulk]
        self._session = self._bulk = None
        self._token = None  # closing the session withdraws it
        self._queriers.clear()
        self._step_pub = self._step_sub = self._step_matching = None
        self._served = False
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
            link = self._link
            self._session = link.session(self) if link is not None else self._open(low_latency=True)
        self._declare(self._session, tuple(op for op in protocol.OPS if op not in protocol.BULK_OPS))
        self._declare_steps(self._session)
        self._connected = True

    def _declare_steps(self, session: zenoh.Session) -> None:
        """The step publisher and reply subscriber, the server watch and the timeout watchdog."""
        in_key, out_key = (key(self.run_id, self.name, k) for k in (protocol.STEP_IN, protocol.STEP_OUT))
        self._step_sub = zenoh_call(lambda: session.declare_subscriber(out_key), what="subscribing to "
                                    "step replies", participant=self.name, call="connect")
        self._step_pub = publisher = zenoh_call(lambda: session.declare_publisher(in_key),
                                                what="declaring the step publisher", participant=self.name,
                                                call="connect")

        def on_matching(status: zenoh.MatchingStatus) -> None:
            self._served = status.matching
            if not status.matching:  # wake a step waiting for a server that is gone
                with contextlib.suppress(zenoh.ZError):  # our own session closing: no one waits
                    session.put(out_key, protocol.pack([-1, None, _GONE]))

        self._step_matching = zenoh_call(lambda: publisher.declare_matching_listener(on_matching),
                                         what="watching the server's step subscriber", participant=self.name,
                                         call="connect")
        deadline = _time.monotonic() + self.connect_timeout_s
        while not publisher.matching_status.matching:
            if _time.monotonic() > deadline:
                raise ParticipantError(self.name, "connect", f"the server at {self.endpoint} answers queries "
                                       f"but does not subscribe to {in_key}: is it an older `cosim serve`?")
            _time.sleep(_MATCH_POLL_S)
        self._served = True
        self._watchdog = _Watchdog(self, session, out_key)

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
                raise self._too_big(op, payload)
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
            raise self._timed_out(op)
        raise self._remote_error(op, err)

    def _serving(self) -> str:
        """`` (serving a, b)`` when this member's server serves other members of its link too."""
        names = [m.name for m in self._link.members if m.endpoint == self.endpoint] if self._link else []
        return f" (serving {', '.join(names)})" if len(names) > 1 else ""

    def _timed_out(self, op: str) -> ParticipantError:
        return ParticipantError(
            self.name, op,
            f"no reply from the server at {self.endpoint}{self._serving()} within "
            f"timeout_s={self.timeout_s:g} s: it is hung or stopped, or the call needs longer "
            "(raise transport.timeout_s)", self._time,
        )

    def _gone(self, op: str) -> ParticipantError:
        self._silent = True
        return ParticipantError(self.name, op, f"no reply from the server at {self.endpoint}"
                                f"{self._serving()}: it stopped or died (is `cosim serve` still running "
                                "there?)", self._time)

    def _remote_error(self, op: str, err: dict[str, Any]) -> ParticipantError:
        remote_time = err.get("time")
        return ParticipantError(
            self.name, err.get("call") or op, f"{err['detail']} (served at {self.endpoint})",
            self._time if remote_time is None else remote_time,
        )

    def _too_big(self, op: str, payload: bytes) -> ParticipantError:
        return ParticipantError(
            self.name, op, f"its inputs take {len(payload)} bytes, more than the "
            f"{LOW_LATENCY_MAX_BYTES} a step's message may carry over zenoh's low-latency link; "
            "pass big data another way (a file, a zenoh topic of its own)", self._time)

    def _query(self, op: str, payload: bytes | None = None) -> Any:
        return self._collect(op, self._send(op, payload))


class _Watchdog:
    """Times out the pending step of a RemoteParticipant: past its deadline, a "timeout" marker
    goes to the participant's own reply subscriber, which wakes the waiting ``finish_step``.

    One daemon thread per remote participant; it sleeps up to timeout_s / 4 (at most 0.5 s)
    between looks, so a step times out between timeout_s and 1.25 timeout_s after it started.
    """

    def __init__(self, owner: RemoteParticipant, session: zenoh.Session, out_key: str):
        self._owner, self._session, self._key = owner, session, out_key
        self._period_s = min(_WATCH_MAX_S, owner.timeout_s / 4)
        self._stopped = threading.Event()
        self._thread = threading.Thread(target=self._watch, name=f"cosim-watchdog-{owner.name}", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        marked = None
        while not self._stopped.wait(self._period_s):
            waited = self._owner._deadline
            if waited is None or waited[0] == marked:
                continue
            if _time.monotonic() > waited[1]:
                marked = waited[0]
                try:
                    self._session.put(self._key, protocol.pack([marked, None, _TIMEOUT]))
                except zenoh.ZError:  # the session is closing: no one waits any more
                    return

    def stop(self) -> None:
        self._stopped.set()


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
