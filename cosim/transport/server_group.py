"""Several participants served from ONE process: one zenoh session, one fan-out callback, one reply.

``cosim serve a.yaml b.yaml`` serves every file's participant on one endpoint. Each keeps what is
its own (a :class:`ParticipantServer` on the group's session: its queryable, its ``.../step/in``
for steps it takes alone, its outputs, its master's liveliness token), but the fan-out steps
``cosim/<run>/step/in`` (:mod:`cosim.transport.fanout`) are taken by the group in ONE callback:
it steps each of its participants that has an entry in the message, in slot order, then sends
ONE reply for all of them on the reply key of the first, ``[seq, ok, result, [[slot, ok,
result], ...]]`` (the first's own reply, then the others'). The master's proxy of that first
participant hands the others theirs (:class:`cosim.transport.zenoh_client.RemoteParticipant`):
one wake-up of the server and one message back instead of one per participant. A reply too big
for one low-latency message goes as one message per participant instead.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Sequence
from typing import Any

import zenoh

from cosim.transport import protocol
from cosim.transport.session import LOW_LATENCY_MAX_BYTES, TransportError, open_session, run_key, zenoh_call
from cosim.transport.zenoh_server import ParticipantServer

log = logging.getLogger(__name__)


class ServerGroup:
    """Serves ``servers`` (each one participant, all of one ``run`` option) on ``endpoint`` in one
    zenoh session until :meth:`stop`; ``once``: stop when a run has ended for every one of them."""

    def __init__(self, servers: Sequence[ParticipantServer], endpoint: str, *, once: bool = False):
        names = [s.name for s in servers]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise TransportError(f"participant '{repeated[0]}' is given twice: each participant served "
                                 "from one process needs a name of its own")
        runs = {s.run for s in servers}
        if len(runs) != 1:
            raise TransportError(f"the participants of one `cosim serve` answer one run id, not "
                                 f"{sorted(runs)}")
        self.servers = list(servers)
        self.run = runs.pop()
        self.endpoint = endpoint
        self.once = once
        self._session: zenoh.Session | None = None
        self._fanout_in: Any = None
        self._stopped = threading.Event()

    @property
    def key_expr(self) -> str:
        """The key expressions of the participants' queryables, comma-separated."""
        return ",".join(s.key_expr for s in self.servers)

    def start(self) -> ServerGroup:
        """Open the session, start every participant's server on it, take the fan-out steps."""
        self._session = session = open_session(listen=[self.endpoint], low_latency=True)
        try:
            for server in self.servers:
                server.start(session, fanout=False)
            fan_key = run_key(self.run, protocol.FANOUT_STEP)
            handler = zenoh.handlers.Callback(self._on_fanout_step, indirect=False)  # zenoh's own thread
            self._fanout_in = zenoh_call(lambda: session.declare_subscriber(fan_key, handler),
                                         what=f"subscribing to the fan-out steps on {fan_key}")
        except BaseException:
            self.close()
            raise
        return self

    def serve_forever(self, poll_s: float = 0.2) -> None:
        """Wait until :meth:`stop` (or, with ``once``, until every participant's run has ended)."""
        while not self._stopped.wait(poll_s):
            if self.once and all(s.finished for s in self.servers):
                return

    def stop(self) -> None:
        """Ask :meth:`serve_forever` to return (safe from a signal handler)."""
        self._stopped.set()

    def close(self) -> None:
        """Stop every participant's server (terminating a participant still set up), close the session."""
        self._stopped.set()
        for server in self.servers:
            server.close()
        session, self._session = self._session, None
        if session is not None:
            with contextlib.suppress(TransportError):  # closing: nothing left to tell anyone
                zenoh_call(session.close, what="closing the zenoh session")

    def __enter__(self) -> ServerGroup:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _on_fanout_step(self, sample: zenoh.Sample) -> None:
        """``[seq, t_s, [[dt_s, inputs] | None, ...]]``: step each of ours with an entry, reply once."""
        run = str(sample.key_expr).split("/")[1]
        ours = sorted((slot, server) for server in self.servers if (slot := server.slot(run)) is not None)
        if not ours:
            return
        try:
            seq, t, entries = protocol.unpack(sample.payload.to_bytes())
            due = [(slot, server, entries[slot]) for slot, server in ours
                   if slot < len(entries) and entries[slot] is not None]
        except Exception as exc:  # noqa: BLE001 - not our payload: tell the master, stay up
            for _, server in ours:
                server._reply_step(run, -1, exc)
            return
        results = [(slot, server, *server.step_result(run, t, entry[0], entry[1]))
                   for slot, server, entry in due]
        if not results:
            return
        _, first, ok, result, _ = results[0]
        others = [[slot, ok_, result_] for slot, _, ok_, result_, _ in results[1:]]
        reply = protocol.pack([seq, ok, result, others])
        if len(reply) <= LOW_LATENCY_MAX_BYTES:
            first.publish_reply(run, first.step_out(run), reply)
        else:  # too big together: one reply each (a participant whose own is too big gets an error)
            for _, server, ok_, result_, _ in results:
                own = protocol.pack([seq, ok_, result_])
                if len(own) > LOW_LATENCY_MAX_BYTES:
                    own = protocol.pack([seq, False, server.too_big_fields(len(own))])
                server.publish_reply(run, server.step_out(run), own)
        for _, server, _, _, published in results:
            if published is not None:
                server.publish_outputs(published)
