"""Plain Python participants for the tests (loaded by path: `.../pyparts.py:name`)."""

from __future__ import annotations


def double(t, inputs):
    """y = 2 u (direct feedthrough)."""
    return {"y": 2.0 * inputs["u"]}


def clock(t, inputs):
    """Outputs the time at the end of the step and how often it was called."""
    return {"t": t, "calls": inputs.get("calls_in", 0) + 1}


def not_a_participant():
    """A factory that returns no Participant: used to test bad sources."""
    return 42
