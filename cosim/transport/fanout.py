"""The remote participants of one master as one fan-out group: one session, one publication per step.

With two participants served in two processes, two step publications (one per participant)
put a whole ``start_step`` of Python and a socket write between the two requests: the second
server started 35-100 us after the first (session 3's trace). A :class:`StepFanout` gives its
members ONE low-latency zenoh session connected to every member's server, and publishes the
steps that start together as ONE message on ``cosim/<run>/step/in``
(:data:`cosim.transport.protocol.FANOUT_STEP`): ``[seq, t_s, [[dt_s, inputs] | None, ...]]``, an
entry per member in the order of the layout told to each server at setup (its ``slot``).
zenoh writes that one message to each server's link in one call, in Rust. Each server takes its
own entry and answers on its own ``.../step/out``, which its member waits for as before.

What a member has on its own stays its own: the reply subscriber and its step numbers (one
counter per link, so a fan-out step has one number), the watchdog that times a step out, the
matching listener that names a vanished server, and the per-participant step key, which a
member still uses when it steps alone (Gauss-Seidel, multi-rate steps where only it is due) or
when the fan-out message would exceed the low-latency link's 65 kB (then each member's own
message goes, and only a member whose own message is too big is refused, by name).
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

import zenoh

from cosim.errors import ParticipantError
from cosim.transport import protocol
from cosim.transport.session import LOW_LATENCY_MAX_BYTES, TransportError, open_session, run_key, zenoh_call
from cosim.transport.zenoh_client import RemoteParticipant


class StepFanout:
    """One session and one step publication for ``members``, remote participants of one run."""

    def __init__(self, members: Sequence[RemoteParticipant]):
        runs = {m.run_id for m in members}
        if len(runs) != 1:
            raise TransportError(f"a fan-out group serves one run, not {sorted(runs)}")
        self.run_id = runs.pop()
        self.members = list(members)
        self._endpoints = list(dict.fromkeys(m.endpoint for m in members))  # each server once, in order
        self._session: zenoh.Session | None = None
        self._publisher: zenoh.Publisher | None = None
        self._users: set[str] = set()
        self._seq = 0
        for slot, member in enumerate(self.members):
            member._link, member._slot = self, slot

    @classmethod
    def of(cls, participants: Sequence[object]) -> StepFanout | None:
        """A group of the remote participants among ``participants`` that have not connected yet
        (a connected one keeps its own session), if there are at least two of one run."""
        remote = [p for p in participants if isinstance(p, RemoteParticipant)
                  and p._link is None and p._session is None]
        by_run: dict[str, list[RemoteParticipant]] = {}
        for p in remote:
            by_run.setdefault(p.run_id, []).append(p)
        groups = [members for members in by_run.values() if len(members) > 1]
        return cls(groups[0]) if len(groups) == 1 else None

    def next_seq(self) -> int:
        """The next step number of the link's members (each member's replies are matched by it)."""
        self._seq += 1
        return self._seq

    def session(self, member: RemoteParticipant) -> zenoh.Session:
        """The shared low-latency session (opened at the first member's need, connected to every
        member's server; a server not up yet is found when it comes)."""
        if self._session is None:
            try:
                self._session = open_session(connect=self._endpoints, low_latency=True)
            except TransportError as exc:
                raise ParticipantError(member.name, "connect", str(exc)) from None
            session, fan_key = self._session, run_key(self.run_id, protocol.FANOUT_STEP)
            self._publisher = zenoh_call(lambda: session.declare_publisher(fan_key),
                                         what=f"declaring the fan-out step publisher {fan_key}",
                                         participant=member.name, call="connect")
        self._users.add(member.name)
        return self._session

    def release(self, member: RemoteParticipant) -> None:
        """``member`` is done with the session; the last one out closes it."""
        self._users.discard(member.name)
        if not self._users and self._session is not None:
            session, self._session, self._publisher = self._session, None, None
            with contextlib.suppress(zenoh.ZError):  # closing: nothing left to tell anyone
                session.close()

    def start(self, t: float, steps: Sequence[tuple[RemoteParticipant, float]]) -> None:
        """Start the steps ``(member, dt_s)`` from ``t`` (s) with one publication; each member's
        ``finish_step`` then waits for its own reply."""
        if len(steps) == 1:
            member, dt = steps[0]
            member.start_step(t, dt)
            return
        entries: list[list | None] = [None] * len(self.members)
        for member, dt in steps:
            member._ready_to_step(t)
            entries[member._slot] = [dt, member._inputs]
        seq = self.next_seq()
        payload = protocol.pack([seq, t, entries])
        if len(payload) > LOW_LATENCY_MAX_BYTES:  # too big for one message: each member's own
            for member, dt in steps:
                member.start_step(t, dt)
            return
        publisher = self._publisher
        first = steps[0][0]
        zenoh_call(lambda: publisher.put(payload), what="publishing a fan-out step",
                   participant=first.name, call="step", time=t)
        carriers: dict[str, RemoteParticipant] = {}
        for member, dt in sorted(steps, key=lambda step: step[0]._slot):
            member._sent(seq, t, dt)
            # one server of several (one endpoint) replies once, on the key of its first member
            member._carrier = carriers.setdefault(member.endpoint, member)

    def deliver(self, seq: int, others: list) -> None:
        """Hand members the replies ``[[slot, ok, result], ...]`` to step ``seq`` that came with
        another member's (a server of several participants, cosim.transport.server_group)."""
        for slot, ok, result in others:
            if 0 <= slot < len(self.members):
                self.members[slot]._early = (seq, ok, result)
