"""Serve one participant over zenoh: the far side of :class:`RemoteParticipant`.

One queryable on ``cosim/<run>/<participant>/*`` (``<run>`` is ``*`` unless a run id
is given, so one server can be reached by any run of a master) answers the ops of
:mod:`cosim.transport.protocol`. Calls reach the participant one at a time, under a
lock, in zenoh's callback thread. Steps arrive as publications, on ``.../step/in`` (this
participant's alone) or on ``cosim/<run>/step/in`` (the steps of several participants in one
message, of which this one takes the entry of the slot its master gave it at setup), and are
answered on ``.../step/out`` (:mod:`cosim.transport.protocol`), in zenoh's own network thread:
no hand-off to a Python thread of zenoh's, which costs a thread wake-up per step. After each
step (and setup, load_state) the outputs are also published on
``cosim/<run>/<participant>/outputs`` (a step's after its reply, so subscribers cost the
master nothing; setup's and load_state's before theirs, so that they come before the first
step's; and only while a subscriber listens, so that no one listening costs nothing).

Several participants of one process (``cosim serve a.yaml b.yaml``) each get a
ParticipantServer on ONE session (``start(session, fanout=False)``), and their
:class:`cosim.transport.server_group.ServerGroup` takes the fan-out steps for all of them.

The participant itself comes from a factory ``run_id -> Participant``: a ``terminate``
drops it and the next ``setup`` builds a fresh one, so a server outlives many runs. It
serves one run at a time: a second run's ``setup`` takes the participant over, and the
first run's later calls are refused with an error naming both runs. A master holds a
liveliness token while it uses the participant; if the token vanishes before
``terminate`` (the master died), the server terminates the participant itself.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping
from typing import Any

import zenoh

from cosim.errors import ParticipantError
from cosim.participant import Participant, Value
from cosim.transport import protocol
from cosim.transport.session import (
    DEFAULT_ENDPOINT,
    LOW_LATENCY_MAX_BYTES,
    TransportError,
    check_key_chunk,
    key,
    open_session,
    run_key,
    zenoh_call,
)

log = logging.getLogger(__name__)

ParticipantFactory = Callable[[str], Participant]
"""Builds a fresh participant for a run id."""

_PUBLISHING_OPS = {"setup", "load_state"}


class ParticipantServer:
    """Serves the participant made by ``factory`` on ``endpoint`` until :meth:`stop`.

    ``once``: stop by itself after the first run ends (terminated, or its master died).
    ``defaults``: parameters and start values of the served participant's own file; the
    master's values at ``setup`` override them.

    Steps run in zenoh's network thread (``Callback(indirect=False)``): zenoh's default hands
    each callback to a Python thread of its own, one thread wake-up more per step (counted:
    ~1 per step in that thread). A long step there does not break the link: a 25 s step was
    answered (the keep-alives wait in the socket; the other side's lease is fed by this side's
    keep-alive task).
    """

    def __init__(
        self,
        factory: ParticipantFactory,
        name: str,
        *,
        endpoint: str = DEFAULT_ENDPOINT,
        run: str | None = None,
        once: bool = False,
        defaults: Mapping[str, Value] | None = None,
    ):
        self.name = check_key_chunk(name, "participant name")
        self.run = "*" if run is None else check_key_chunk(run, "run id")
        self.endpoint = endpoint
        self.once = once
        self._factory = factory
        self._defaults = dict(defaults or {})
        self._participant: Participant | None = None
        self._set_up = False
        self._time: float | None = None
        self._steps = 0
        self._run_id: str | None = None
        self._finished = False  # a run has terminated the participant (for ``once``)
        self._lock = threading.Lock()
        self._stopped = threading.Event()
        self._session: zenoh.Session | None = None
        self._shared = False  # the session is a ServerGroup's
        self._queryable: Any = None
        self._masters: Any = None
        self._publisher: zenoh.Publisher | None = None
        self._step_out: zenoh.Publisher | None = None  # replies to steps, of the run set up
        self._step_in: Any = None
        self._fanout_in: Any = None
        self._slots: dict[str, int] = {}  # run -> this participant's slot in its fan-out steps
        self._watched = False  # a subscriber matches the publisher: only then are outputs packed and sent
        self._watch: Any = None
        self._handlers: dict[str, Callable[[str, bytes], Any]] = {
            "describe": self._describe,
            "setup": self._setup,
            "set": self._set,
            "save_state": self._save_state,
            "load_state": self._load_state,
            "terminate": self._terminate,
        }

    @property
    def finished(self) -> bool:
        """Whether a run has ended here (terminated, or its master died)."""
        return self._finished

    def slot(self, run: str) -> int | None:
        """This participant's slot in the fan-out steps of ``run`` (told at setup), if any."""
        return self._slots.get(run)

    @property
    def key_expr(self) -> str:
        """The key expression the queryable answers on."""
        return key(self.run, self.name, "*")

    def start(self, session: zenoh.Session | None = None, *, fanout: bool = True) -> ParticipantServer:
        """Open the session (listening on the endpoint), declare the queryable, watch masters.

        ``session``: serve on this session instead (a :class:`cosim.transport.server_group.ServerGroup`
        of several participants in one process shares one); ``fanout=False``: leave the fan-out
        steps ``cosim/<run>/step/in`` to that group, which steps all its participants in one callback.
        """
        # low latency for the masters' per-step sessions; their normal sessions fall back to the
        # normal transport on the same endpoint (cosim.transport.session)
        self._shared = session is not None
        self._session = session if session is not None else open_session(listen=[self.endpoint],
                                                                           low_latency=True)
        session = self._session
        self._queryable = zenoh_call(
            lambda: session.declare_queryable(self.key_expr, self._on_query),
            what=f"declaring the queryable {self.key_expr}",
        )
        step_key = key(self.run, self.name, protocol.STEP_IN)
        handler = zenoh.handlers.Callback(self._on_step, indirect=False)  # no hop: see the class docstring
        self._step_in = zenoh_call(lambda: session.declare_subscriber(step_key, handler),
                                   what=f"subscribing to the steps on {step_key}")
        if fanout:
            fan_key = run_key(self.run, protocol.FANOUT_STEP)
            fan_handler = zenoh.handlers.Callback(self._on_fanout_step, indirect=False)
            self._fanout_in = zenoh_call(lambda: session.declare_subscriber(fan_key, fan_handler),
                                         what=f"subscribing to the fan-out steps on {fan_key}")
        token_key = key(self.run, self.name, protocol.MASTER_TOKEN)
        self._masters = zenoh_call(
            lambda: session.liveliness().declare_subscriber(token_key, self._on_master_token),
            what=f"watching the liveliness of masters on {token_key}",
        )
        return self

    def serve_forever(self, poll_s: float = 0.2) -> None:
        """Wait until :meth:`stop`; polling keeps the main thread responsive to signals."""
        while not self._stopped.wait(poll_s):
            pass

    def stop(self) -> None:
        """Ask :meth:`serve_forever` to return (safe from a signal handler)."""
        self._stopped.set()

    def close(self) -> None:
        """Undeclare everything, terminate a participant still set up, close the session."""
        self._stopped.set()
        if self._session is not None:
            session, self._session = self._session, None
            if not self._shared:  # a group's session is the group's to close
                zenoh_call(session.close, what="closing the zenoh session")
        with self._lock:
            self._drop_participant()

    def __enter__(self) -> ParticipantServer:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # -- the queryable -----------------------------------------------------------------

    def _on_query(self, query: zenoh.Query) -> None:
        key_expr = str(query.key_expr)
        chunks = key_expr.split("/")
        run, op = chunks[1], chunks[-1]
        payload = query.payload.to_bytes() if query.payload is not None else b""
        published: tuple[float | None, dict[str, Any]] | None = None
        with self._lock:
            try:
                handler = self._handlers.get(op)
                if handler is None:
                    raise ParticipantError(self.name, op, f"unknown op (known: {', '.join(protocol.OPS)})")
                result = handler(run, payload)
                reply = protocol.pack(result)
                if len(reply) > LOW_LATENCY_MAX_BYTES and op not in protocol.BULK_OPS:
                    raise ParticipantError(
                        self.name, op, f"its reply takes {len(reply)} bytes, more than the "
                        f"{LOW_LATENCY_MAX_BYTES} a step's message may carry over zenoh's low-latency "
                        "link; give big data another way (a file, a zenoh topic of its own)", self._time)
                if op in _PUBLISHING_OPS and self._watched:
                    published = (self._time, result)
            except Exception as exc:  # noqa: BLE001 - a server outlives its participant's failures
                log.warning("participant '%s': %s failed: %s", self.name, op, exc)
                self._reply(query, protocol.error_payload(exc, op, self._time), error=True)
                return
        if published is not None:  # before the reply: the next step (another thread) publishes after it
            self.publish_outputs(published)
        self._reply(query, reply, error=False)
        if self.once and self._finished:
            self._stopped.set()

    def _on_step(self, sample: zenoh.Sample) -> None:
        """A step's request ``[seq, t_s, dt_s, inputs]``: step, then publish ``[seq, ok, result]``."""
        run = str(sample.key_expr).split("/")[1]
        try:
            seq, t, dt, inputs = protocol.unpack(sample.payload.to_bytes())
        except Exception as exc:  # noqa: BLE001 - not our payload: tell the master, stay up
            self._reply_step(run, -1, exc)
            return
        self._step_and_reply(run, seq, t, dt, inputs)

    def _on_fanout_step(self, sample: zenoh.Sample) -> None:
        """Several participants' steps ``[seq, t_s, [[dt_s, inputs] | None, ...]]``: this one's
        entry is at the slot its run gave it at setup; no entry (or no slot): not ours to step."""
        run = str(sample.key_expr).split("/")[1]
        slot = self._slots.get(run)
        if slot is None:
            return
        try:
            seq, t, entries = protocol.unpack(sample.payload.to_bytes())
            entry = entries[slot] if slot < len(entries) else None
        except Exception as exc:  # noqa: BLE001 - not our payload: tell the master, stay up
            self._reply_step(run, -1, exc)
            return
        if entry is not None:
            self._step_and_reply(run, seq, t, entry[0], entry[1])

    def _reply_step(self, run: str, seq: int, exc: BaseException) -> None:
        log.warning("participant '%s': step failed: %s", self.name, exc)
        reply = protocol.pack([seq, False, protocol.error_fields(exc, "step", self._time)])
        self.publish_reply(run, self.step_out(run), reply)

    def _step_and_reply(self, run: str, seq: int, t: float, dt: float, inputs: dict[str, Value]) -> None:
        """Step, then publish ``[seq, ok, result]`` on the run's reply key (and the outputs)."""
        ok, result, published = self.step_result(run, t, dt, inputs)
        reply = protocol.pack([seq, ok, result])
        if len(reply) > LOW_LATENCY_MAX_BYTES:
            reply, published = protocol.pack([seq, False, self.too_big_fields(len(reply))]), None
        self.publish_reply(run, self.step_out(run), reply)
        if published is not None:
            self.publish_outputs(published)

    def step_result(self, run: str, t: float, dt: float, inputs: dict[str, Value]
                    ) -> tuple[bool, Any, tuple[float | None, dict[str, Any]] | None]:
        """Step the participant of ``run`` from ``t`` by ``dt`` (s) with ``inputs``: ``(True, outputs,
        what to publish to live subscribers or None)``, or ``(False, error fields, None)``."""
        with self._lock:
            try:
                participant = self._require_setup("step", run)
                self._time = t
                if inputs:
                    participant.set_inputs(inputs)
                participant.step(t, dt)
                self._time = t + dt
                self._steps += 1
                outputs = participant.get_outputs()
                return True, outputs, ((self._time, outputs) if self._watched else None)
            except Exception as exc:  # noqa: BLE001 - a server outlives its participant's failures
                log.warning("participant '%s': step failed: %s", self.name, exc)
                return False, protocol.error_fields(exc, "step", self._time), None

    def too_big_fields(self, size: int) -> dict[str, Any]:
        """The error of a step whose reply (``size`` bytes) does not fit one low-latency message."""
        log.warning("participant '%s': a step's reply of %d bytes is too big for one message", self.name,
                    size)
        exc = ParticipantError(
            self.name, "step", f"its reply takes {size} bytes, more than the {LOW_LATENCY_MAX_BYTES} a "
            "step's message may carry over zenoh's low-latency link; give big data another way (a file, "
            "a zenoh topic of its own)", self._time)
        return protocol.error_fields(exc, "step", self._time)

    def step_out(self, run: str) -> zenoh.Publisher | None:
        """The publisher of the step replies of ``run``, if it is the run set up here."""
        return self._step_out if run == self._run_id else None

    def publish_reply(self, run: str, out: zenoh.Publisher | None, reply: bytes) -> None:
        """Send a step's reply on ``out``, or on the run's own reply key if it is not the run set up."""
        session = self._session
        try:
            if out is not None:
                zenoh_call(lambda: out.put(reply), what="replying to a step")
            elif session is not None:  # a run not (or no longer) set up here: tell it on its own key
                zenoh_call(lambda: session.put(key(run, self.name, protocol.STEP_OUT), reply),
                           what="replying to a step")
        except TransportError as exc:  # the master is gone: nothing to tell
            log.warning("participant '%s': %s", self.name, exc)

    def publish_outputs(self, published: tuple[float | None, dict[str, Any]]) -> None:
        """Publish ``(t_s, outputs)`` to live subscribers (a failure is logged: they are optional)."""
        publisher = self._publisher
        if publisher is None:
            return
        try:
            zenoh_call(lambda: publisher.put(protocol.pack(list(published))), what="publishing outputs")
        except TransportError as exc:  # watchers are optional: the run goes on without them
            log.warning("participant '%s': %s", self.name, exc)

    def _on_master_token(self, sample: zenoh.Sample) -> None:
        """A master's token is gone: if it had not terminated its participant, do it for it."""
        if sample.kind != zenoh.SampleKind.DELETE:
            return
        run = str(sample.key_expr).split("/")[1]
        with self._lock:
            if not (self._set_up and run == self._run_id):
                return
            log.warning("run %s: its master is gone without terminating participant '%s': terminating it",
                        run, self.name)
            self._drop_participant()
            self._finished = True
        if self.once:
            self._stopped.set()

    def _reply(self, query: zenoh.Query, payload: bytes, *, error: bool) -> None:
        send = (lambda: query.reply_err(payload)) if error else (lambda: query.reply(query.key_expr, payload))
        try:
            zenoh_call(send, what=f"replying to {query.key_expr}")
        except TransportError as exc:  # the querier is gone (timed out or died): nothing to tell
            log.warning("participant '%s': %s", self.name, exc)
        finally:
            query.drop()  # sends the final: the querier's channel closes now, not at its timeout

    # -- the ops ------------------------------------------------------------------------

    def _ensure_participant(self, run: str) -> Participant:
        if self._participant is None:
            self._participant = self._factory(run)
        return self._participant

    def _require_setup(self, op: str, run: str) -> Participant:
        if self._participant is None or not self._set_up:
            raise ParticipantError(self.name, op, "the served participant is not set up: call setup first")
        if run != self._run_id:
            raise ParticipantError(
                self.name, op, f"run '{self._run_id}' set this served participant up after run '{run}' "
                "did: one server serves one run at a time (start another `cosim serve` for a second run)")
        return self._participant

    def _drop_participant(self) -> None:
        participant, self._participant, self._set_up = self._participant, None, False
        if participant is not None:
            try:
                participant.terminate()
            except Exception as exc:  # noqa: BLE001 - cleanup must not hide the error that led here
                log.warning("participant '%s': terminate failed: %s", self.name, exc)

    def _describe(self, run: str, _payload: bytes) -> dict[str, Any]:
        participant = self._ensure_participant(run)
        return {
            "name": self.name,
            "variables": [protocol.variable_to_wire(v) for v in participant.variables()],
            "can_save_state": bool(participant.can_save_state),
            "direct_feedthrough": bool(getattr(participant, "direct_feedthrough", False)),
        }

    def _setup(self, run: str, payload: bytes) -> dict[str, Any]:
        start_time, parameters, _run, slot = protocol.unpack(payload)  # the key names the run too
        if self._set_up:  # a previous master left without terminate: start afresh
            log.warning("run %s takes participant '%s' over from run %s, which never terminated it",
                        run, self.name, self._run_id)
            self._drop_participant()
        participant = self._ensure_participant(run)
        self._time = start_time
        participant.setup(start_time, {**self._defaults, **(parameters or {})})
        self._set_up = True
        self._steps = 0
        self._run_id = run
        if slot is not None:
            self._slots[run] = slot
            while len(self._slots) > 16:  # runs long gone: keep the newest
                del self._slots[next(iter(self._slots))]
        self._declare_publisher(self._run_id)
        log.info("run %s: participant '%s' set up at t=%g s", self._run_id, self.name, start_time)
        return participant.get_outputs()

    def _declare_publisher(self, run: str) -> None:
        if self._publisher is not None:
            zenoh_call(self._publisher.undeclare, what="undeclaring the outputs publisher")
            self._publisher = self._watch = None
            self._watched = False
        if self._step_out is not None:
            zenoh_call(self._step_out.undeclare, what="undeclaring the step replies' publisher")
            self._step_out = None
        session = self._session
        if session is not None:
            step_key = key(run, self.name, protocol.STEP_OUT)
            self._step_out = zenoh_call(lambda: session.declare_publisher(step_key),
                                        what=f"declaring the publisher {step_key}")
            out_key = key(run, self.name, protocol.OUTPUTS_OP)
            self._publisher = publisher = zenoh_call(
                lambda: session.declare_publisher(out_key), what=f"declaring the publisher {out_key}"
            )
            self._watched = publisher.matching_status.matching

            def on_matching(status: zenoh.MatchingStatus) -> None:
                self._watched = status.matching

            self._watch = zenoh_call(lambda: publisher.declare_matching_listener(on_matching),
                                     what=f"watching the subscribers of {out_key}")

    def _set(self, run: str, payload: bytes) -> dict[str, Any]:
        participant = self._require_setup("set", run)
        participant.set_inputs(protocol.unpack(payload))
        return participant.get_outputs()

    def _save_state(self, run: str, _payload: bytes) -> bytes:
        return self._require_setup("save_state", run).save_state()

    def _load_state(self, run: str, payload: bytes) -> dict[str, Any]:
        participant = self._require_setup("load_state", run)
        participant.load_state(protocol.unpack(payload))
        return participant.get_outputs()

    def _terminate(self, run: str, _payload: bytes) -> None:
        if self._set_up and run != self._run_id:  # a run taken over: leave the current one alone
            log.warning("run %s terminated, but participant '%s' serves run %s now", run, self.name,
                        self._run_id)
            return None
        log.info("run %s: participant '%s' terminated after %d steps, at t=%g s",
                 self._run_id, self.name, self._steps, self._time or 0.0)
        participant, self._participant, self._set_up = self._participant, None, False
        self._finished = True
        if participant is not None:
            participant.terminate()  # its failure goes back to the master
        return None
