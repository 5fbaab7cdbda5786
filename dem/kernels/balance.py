"""The finish pass of a 2-chunk thread team, split by measured cost (driver.team_steps).

The pair pass cannot be rebalanced without changing results: the chunk bounds fix the order in
which each particle's forces are summed. The finish pass (buffers, gravity, closing half kick,
next drift) is per-particle arithmetic, so it may be split anywhere and by either thread, and
chunk 0's particles may even be finished before the barrier after the forces: in a half list
(partners j > i) no other chunk writes their forces or reads their state. So chunk 0
pre-finishes particles 0..e-1 while chunk 1 is still in its (longer) pair pass, and after the
barrier the rest, e..n-1, is cut at f so that both arrive at the next barrier together.

The plan comes from smoothed TSC timings of earlier steps: P0, P1 the pair passes, a and b the
finish cost of one particle of chunk 0 and of chunk 1 (which adds chunk 0's buffer). Both
threads compute it from the same shared numbers with the same code, so they agree on e and f
without another barrier; the model persists across calls in red[BAL:BAL + MODEL + 1]. Results never
depend on the plan (bitwise equal to the serial loop whatever e and f are).

Stamps of step s in red[8 t + 2 + 3 q:...] with q = s % 2 (double-buffered: a thread reads
step s - 1's after the next barrier while its partner may already write step s's):
chunk 0: P0, pre-finish cycles; chunk 1: P1, its post-barrier finish cycles; each: the TSC at
its arrival at the next step's first barrier (a correction for what the model misses).
"""

from __future__ import annotations

from numba import njit

from dem.kernels.sync import MAX_TEAM

BAL = 8 * MAX_TEAM - 8  # the persistent model: P0, P1, a, b, corr (TSC cycles), valid (> 0)
MODEL = 5
A0, B0 = 20.0, 40.0  # first guesses of a and b (cycles per particle, 5k bed at 2.6 GHz)
SMOOTH = 0.125  # weight of a new measurement
OUTLIER = 3.0  # a measurement above 3x the model is a preempted thread: ignored


@njit(cache=True, nogil=True)
def load_model(red, model):  # pragma: no cover - compiled
    """model[:] = the persisted P0, P1, a, b, corr (first guesses when there are none)."""
    if red[BAL + MODEL] > 0.0:
        for k in range(MODEL):
            model[k] = red[BAL + k]
    else:
        model[0], model[1], model[2], model[3], model[4] = 0.0, 0.0, A0, B0, 0.0


@njit(cache=True, nogil=True)
def save_model(red, model):  # pragma: no cover - compiled
    for k in range(MODEL):
        red[BAL + k] = model[k]
    red[BAL + MODEL] = 1.0


@njit(cache=True, nogil=True)
def plan(model, b1, n):  # pragma: no cover - compiled
    """(e, f): chunk 0 finishes 0..e-1 before the barrier and e..f-1 after it, chunk 1 f..n-1
    (b1 = bounds[1])."""
    p0, p1 = model[0], model[1]
    a, b = max(model[2], 1.0), max(model[3], 1.0)
    e = int(min(max((p1 - p0) / a, 0.0), float(b1)))  # what chunk 0 can do while chunk 1 still pairs
    own = a * (b1 - e)
    rest = own + b * (n - b1)
    # after the barrier both start together: halve the rest, less what chunk 0 was measured late
    share = min(max(0.5 * rest - model[4], 0.0), rest)
    f = e + int(share / a) if share <= own else b1 + int((share - own) / b)
    return e, min(max(f, e), n)


@njit(cache=True, nogil=True)
def _blend(old, new):  # pragma: no cover - compiled
    if old <= 0.0:
        return new
    if new > OUTLIER * old:
        return old
    return old + SMOOTH * (new - old)


@njit(cache=True, nogil=True)
def learn(model, red, q, e, f, b1, n):  # pragma: no cover - compiled
    """Update the model with the stamps of the step of parity q (plan e, f; bounds[1] = b1)."""
    model[0] = _blend(model[0], red[2 + 3 * q])
    model[1] = _blend(model[1], red[8 + 2 + 3 * q])
    a = model[2]
    if e >= 64:
        a = _blend(a, red[2 + 3 * q + 1] / e)
        model[2] = a
    n1 = n - max(f, b1)
    if n1 >= 64:
        model[3] = _blend(model[3], max(red[8 + 2 + 3 * q + 1] - a * max(b1 - f, 0), 0.0) / n1)
    # what the cost model misses: chunk 0's lateness at the next barrier (integral control; moving
    # work d from one thread to the other changes the lateness by 2 d); a preempted step is ignored
    late = red[2 + 3 * q + 2] - red[8 + 2 + 3 * q + 2]
    if abs(late) < 0.25 * (model[0] + model[1]):
        model[4] += 0.5 * SMOOTH * late


@njit(cache=True, nogil=True)
def stamp(red, t, q, k, cyc):  # pragma: no cover - compiled
    """Chunk t's measurement k (0: pair pass, 1: its finish part, 2: TSC at the next barrier) of the
    step of parity q."""
    red[8 * t + 2 + 3 * q + k] = float(cyc)
