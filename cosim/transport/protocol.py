"""What travels over zenoh between the master's RemoteParticipant and ``cosim serve``.

Payloads are msgpack (a dependency of fmpy, so always installed): a step's request and
reply are a few dozen bytes each; packing and unpacking both took 4 us here against 20 us
with JSON, which also turns every float into text and back. Values keep their type
(float bit for bit, int, bool, str, bytes).

Requests (query payloads) and replies, by op, the last chunk of ``cosim/<run>/<participant>/<op>``:

- ``describe``: nothing -> ``{"name", "variables", "can_save_state", "direct_feedthrough"}``
- ``setup``: ``[start_time_s, parameters, run, slot]`` -> outputs (``slot``: this participant's
  index in the run's fan-out layout, or None when its steps always come on its own key)
- ``set``: inputs -> outputs after the inputs are set
- ``save_state``: nothing -> state bytes
- ``load_state``: state bytes -> outputs
- ``terminate``: nothing -> None

Steps do not take a query. A step of one participant: the master PUBLISHES ``[seq, t_s, dt_s,
inputs]`` on ``cosim/<run>/<participant>/step/in``. The steps of several participants that start
together (a Jacobi step, or a Gauss-Seidel group without mutual dependency) take ONE publication
on ``cosim/<run>/step/in`` (:data:`FANOUT_STEP`): ``[seq, t_s, [[dt_s, inputs] | None, ...]]``,
one entry per slot of the layout agreed at setup (None: that participant does not step now).
Either way the server publishes ``[seq, True, outputs]`` (or ``[seq, False, error]``,
:func:`error_fields`) on ``cosim/<run>/<participant>/step/out``; a server of several participants
answers a fan-out step ONCE, on the key of the first of them that stepped, ``[seq, ok, result,
[[slot, ok, result], ...]]`` (the others' replies after its own). A zenoh get costs a timeout task
on zenoh's timer thread and a second (final) message per query; a pair of publications does
neither, and its round trip costs about half (README, transport). ``seq`` counts the steps of a
master, so a late reply to a step that timed out is recognised and dropped. (The ``step`` query
of sessions 1-3 is gone: no master of this version sends it.)

A failed call replies with ``reply_err`` carrying :func:`error_payload`; outputs are
also published on ``cosim/<run>/<participant>/outputs`` as ``[t_s, outputs]``. A master
holds the liveliness token ``cosim/<run>/<participant>/master`` while it uses a participant:
when it vanishes (the master died), the server terminates the participant by itself.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import msgpack

from cosim.errors import ParticipantError
from cosim.participant import Variable

OPS = ("describe", "setup", "set", "save_state", "load_state", "terminate")
BULK_OPS = ("describe", "save_state", "load_state")
"""Ops a master sends over a normal zenoh session, as their payloads (variable lists, a DEM
checkpoint) may exceed what one low-latency message carries; the others take its low-latency
session (:mod:`cosim.transport.session`) and must fit LOW_LATENCY_MAX_BYTES."""
STEP_IN = "step/in"
STEP_OUT = "step/out"
"""The last chunks of the keys of a step's request and reply publications."""
FANOUT_STEP = "step/in"
"""``cosim/<run>/step/in``: the one publication of the steps of several participants."""
OUTPUTS_OP = "outputs"
MASTER_TOKEN = "master"
"""Liveliness token ``cosim/<run>/<participant>/master`` a master holds from setup to terminate."""

_packer = msgpack.Packer(use_bin_type=True)


def pack(obj: Any) -> bytes:
    """Serialise a request or reply."""
    return _packer.pack(obj)


def unpack(data: bytes) -> Any:
    """Deserialise a request or reply (str keys, bytes stay bytes)."""
    return msgpack.unpackb(data, raw=False, use_list=True, strict_map_key=False)


def variable_to_wire(var: Variable) -> dict[str, Any]:
    """A Variable as a plain mapping."""
    return asdict(var)


def variable_from_wire(data: dict[str, Any]) -> Variable:
    """The inverse of :func:`variable_to_wire`; unknown fields from a newer server are ignored."""
    fields = {k: data[k] for k in Variable.__dataclass_fields__ if k in data}
    return Variable(**fields)


def error_fields(exc: BaseException, call: str, time: float | None) -> dict[str, Any]:
    """A failed call: the error's kind, the call, the detail and the time."""
    detail = exc.detail if isinstance(exc, ParticipantError) else f"{type(exc).__name__}: {exc}"
    remote_call = exc.call if isinstance(exc, ParticipantError) else call
    if isinstance(exc, ParticipantError) and exc.time is not None:
        time = exc.time
    return {"type": type(exc).__name__, "call": remote_call, "detail": detail, "time": time}


def error_payload(exc: BaseException, call: str, time: float | None) -> bytes:
    """The reply to a failed query: :func:`error_fields`, packed."""
    return pack(error_fields(exc, call, time))


def error_from_payload(data: bytes) -> dict[str, Any]:
    """Decode :func:`error_payload`; a payload not ours (zenoh's own, e.g. 'Timeout') is kept as text."""
    try:
        decoded = unpack(data)
    except (ValueError, msgpack.UnpackException):
        decoded = None
    if isinstance(decoded, dict) and "detail" in decoded:
        return decoded
    return {"type": "zenoh", "call": None, "detail": data.decode("utf-8", "replace"), "time": None}
