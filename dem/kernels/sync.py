"""Atomics and a spin-then-sleep barrier for a persistent team of threads inside one prange region.

One OpenMP region per ``step(n)`` call instead of two per step: each chunk of the prange runs
the whole step loop on its own particles and the chunks meet at a barrier between phases.
numba has no atomics, so the intrinsics below emit LLVM atomic loads/stores and compare-and-swap
(acquire/release order: the data a chunk wrote before its barrier store is visible to the
partner after its barrier load), the x86 ``pause`` hint and Linux futex wait/wake (libc
``syscall``).

The barrier spins briefly (~10 us: a balanced phase ends within microseconds of the partner's),
then sleeps on a futex that the arriving chunk wakes, so on a loaded machine the waiting thread
neither holds the core the late one needs nor spends its scheduler share, and it is back at
once when woken (as OpenMP's own sleeping threads). Measured against the alternatives: a
sched_yield loop kept it runnable (0.63x one thread with two busy processes on the cores),
50 us naps added their latency to every late barrier (PERFORMANCE.md).

Sync array layout (int64): [GATE] the handshake, [EPOCH + 8 t] the barrier count of
chunk t (a cache line apart), [RESULT], [RESULT + 1] steps done and status, [SLEEPERS] threads
in (or about to enter) a futex wait, [SPIN_AT] the spin budget (TSC cycles; 0: SPIN_CYCLES;
kept across calls), [WAITED + 8 t], [WAITED + 8 t + 1] the TSC cycles chunk t waited at
barriers and spent in the region, [WAITED + 8 t + 2] its futex sleeps.
"""

from __future__ import annotations

import platform
import sys

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

TEAM_SUPPORTED = sys.platform.startswith("linux") and platform.machine().lower() in ("x86_64", "amd64")
"""The intrinsics below use x86-64 Linux syscall numbers (futex 202, sched_{set,get}affinity 203/204)
and the x86 ``pause``: elsewhere the thread teams are not used (OpenMP regions or one thread)."""

GATE, RESULT, SLEEPERS, SPIN_AT, PIN_AT, EPOCH = 0, 2, 4, 6, 7, 8
MAX_TEAM = 16
WAITED = EPOCH + 8 * MAX_TEAM
SYNC_LEN = WAITED + 8 * MAX_TEAM
# TSC cycles (~50 us at 2.6 GHz) a waiting thread spins before it sleeps: on a quiet machine a
# balanced team's barrier gaps are ~10-20 us, a futex wake-up costs 10-40 us on this KVM guest
SPIN_CYCLES = 130_000
SPIN_SHORT = 26_000  # ~10 us: for threads left unpinned among busy processes (Simulation.team_pin)
JOIN_SPINS = 200  # join: pause iterations (~50 ns each here) before it polls with naps
SLEEP_US = 50  # join: polls every 50 us (+ the kernel's timer slack) for partners to start
JOIN_CYCLES = 20_000_000  # TSC cycles (~8 ms at 2.6 GHz) chunk 0 waits for its partners to start


def _item_ptr(context, builder, aty, arr, idx):
    ary = context.make_array(aty)(context, builder, arr)
    i = context.cast(builder, idx, types.int64, types.intp)
    return cgutils.get_item_pointer(context, builder, aty, ary, [i], wraparound=False)


@intrinsic
def load_acquire(typingctx, arr, idx):
    """arr[idx] (int64 array) as an atomic acquire load."""
    def codegen(context, builder, sig, args):
        ptr = _item_ptr(context, builder, sig.args[0], args[0], args[1])
        return builder.load_atomic(ptr, "acquire", 8)
    return types.int64(arr, types.int64), codegen


@intrinsic
def fetch_add(typingctx, arr, idx, val):
    """Atomically arr[idx] += val (sequentially consistent); returns the old value."""
    def codegen(context, builder, sig, args):
        ptr = _item_ptr(context, builder, sig.args[0], args[0], args[1])
        return builder.atomic_rmw("add", ptr, args[2], "seq_cst")
    return types.int64(arr, types.int64, types.int64), codegen


@intrinsic
def store_seq_cst(typingctx, arr, idx, val):
    """arr[idx] = val (int64 array) as a sequentially consistent atomic store."""
    def codegen(context, builder, sig, args):
        ptr = _item_ptr(context, builder, sig.args[0], args[0], args[1])
        builder.store_atomic(args[2], ptr, "seq_cst", 8)
        return context.get_dummy_value()
    return types.void(arr, types.int64, types.int64), codegen


def _futex(context, builder, aty, arr, idx, op, val, timeout_ns):
    """syscall(SYS_futex, &low 32 bits of arr[idx], op, val, timeout or NULL, NULL, 0)."""
    i32, i64 = ir.IntType(32), ir.IntType(64)
    ptr = builder.bitcast(_item_ptr(context, builder, aty, arr, idx), i32.as_pointer())  # little-endian
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i64, [i64], var_arg=True), "syscall")
    null = ir.Constant(i64.as_pointer(), None)
    ts = null
    if timeout_ns:
        ts = cgutils.alloca_once(builder, ir.ArrayType(i64, 2))
        builder.store(ir.Constant(ir.ArrayType(i64, 2), [0, timeout_ns]), ts)
        ts = builder.bitcast(ts, i64.as_pointer())
    return builder.call(fn, [ir.Constant(i64, 202), ptr, ir.Constant(i32, op), val, ts, null,
                             ir.Constant(i32, 0)])


@intrinsic
def futex_wait(typingctx, arr, idx, expected):
    """Sleep while the low 32 bits of arr[idx] equal expected (woken by futex_wake, at most 1 ms)."""
    def codegen(context, builder, sig, args):
        val = builder.trunc(args[2], ir.IntType(32))
        _futex(context, builder, sig.args[0], args[0], args[1], 128, val, 1_000_000)  # FUTEX_WAIT_PRIVATE
        return context.get_dummy_value()
    return types.void(arr, types.int64, types.int64), codegen


@intrinsic
def futex_wake(typingctx, arr, idx):
    """Wake every thread sleeping in futex_wait on arr[idx]."""
    def codegen(context, builder, sig, args):
        _futex(context, builder, sig.args[0], args[0], args[1], 129,  # FUTEX_WAKE_PRIVATE
               ir.Constant(ir.IntType(32), 2**31 - 1), 0)
        return context.get_dummy_value()
    return types.void(arr, types.int64), codegen


@intrinsic
def compare_swap(typingctx, arr, idx, old, new):
    """Atomically: if arr[idx] == old then arr[idx] = new; returns the value found."""
    def codegen(context, builder, sig, args):
        ptr = _item_ptr(context, builder, sig.args[0], args[0], args[1])
        res = builder.cmpxchg(ptr, args[2], args[3], "seq_cst", "seq_cst")
        return builder.extract_value(res, 0)
    return types.int64(arr, types.int64, types.int64, types.int64), codegen


@intrinsic
def cpu_pause(typingctx):
    """The x86 spin-wait hint (saves power, leaves the pipeline to the other work)."""
    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), []),
                                            "llvm.x86.sse2.pause")
        builder.call(fn, [])
        return context.get_dummy_value()
    return types.void(), codegen


@intrinsic
def os_yield(typingctx):
    """libc sched_yield(): give the core to another runnable thread."""
    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(32), []),
                                            "sched_yield")
        builder.call(fn, [])
        return context.get_dummy_value()
    return types.void(), codegen


@intrinsic
def os_sleep_us(typingctx, us):
    """libc usleep(us): sleep (not runnable) for at least us microseconds."""
    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(32), [ir.IntType(32)]),
                                            "usleep")
        builder.call(fn, [builder.trunc(args[0], ir.IntType(32))])
        return context.get_dummy_value()
    return types.void(types.int64), codegen


@intrinsic
def affinity(typingctx, op, mask):
    """Linux sched_setaffinity (op 203) / sched_getaffinity (op 204) of the calling thread with
    mask, an int64[16] CPU bit set (1024 CPUs); returns the syscall's result (< 0: failed)."""
    def codegen(context, builder, sig, args):
        i64 = ir.IntType(64)
        ary = context.make_array(sig.args[1])(context, builder, args[1])
        ptr = builder.bitcast(ary.data, i64.as_pointer())
        fnty = ir.FunctionType(i64, [i64], var_arg=True)
        fn = cgutils.get_or_insert_function(builder.module, fnty, "syscall")
        return builder.call(fn, [args[0], ir.Constant(i64, 0), ir.Constant(i64, 128), ptr])
    return types.int64(types.int64, mask), codegen


@intrinsic
def cycles(typingctx):
    """The CPU's time-stamp counter (cycles; for timeouts only)."""
    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                            "llvm.readcyclecounter")
        return builder.call(fn, [])
    return types.int64(), codegen


@njit(cache=True, nogil=True)
def barrier(sync, t, nt, b):  # pragma: no cover - compiled
    """Chunk t of nt arrives at barrier number b (1, 2, ...) and waits for the others; returns
    the TSC cycles it waited (the load imbalance the benchmark reports). It spins for up to
    sync[SPIN_AT] TSC cycles (SPIN_CYCLES when 0), then sleeps on a futex; each sleep counts
    in sync[WAITED + 8 t + 2]."""
    store_seq_cst(sync, EPOCH + 8 * t, b)
    if load_acquire(sync, SLEEPERS) > 0:
        futex_wake(sync, EPOCH + 8 * t)
    budget = sync[SPIN_AT]
    if budget <= 0:
        budget = SPIN_CYCLES
    t0 = cycles()
    for u in range(nt):
        if u == t:
            continue
        while True:
            e = load_acquire(sync, EPOCH + 8 * u)
            if e >= b:
                break
            if cycles() - t0 < budget:
                cpu_pause()
                continue
            # announce the sleep, then look again: either the arriving chunk sees SLEEPERS > 0 and
            # wakes us, or we see its new epoch (both sides sequentially consistent)
            fetch_add(sync, SLEEPERS, 1)
            e = load_acquire(sync, EPOCH + 8 * u)
            if e < b:
                sync[WAITED + 8 * t + 2] += 1
                futex_wait(sync, EPOCH + 8 * u, e)  # returns at once if the epoch moved meanwhile
            fetch_add(sync, SLEEPERS, -1)
    return cycles() - t0


@njit(cache=True, nogil=True)
def pin(t, nt, saved):  # pragma: no cover - compiled
    """Bind the calling thread (chunk t of nt) to the t-th CPU it may use, saving its mask in
    saved (int64[16]); False (nothing changed) when it may use fewer than nt CPUs."""
    if affinity(204, saved) < 0:
        return False
    k = 0
    for w in range(16 * 64):
        if (saved[w >> 6] >> (w & 63)) & 1:
            if k == t:
                one = np.zeros(16, dtype=np.int64)
                one[w >> 6] = 1 << (w & 63)
                for u in range(w + 1, 16 * 64):  # enough CPUs for the team?
                    if (saved[u >> 6] >> (u & 63)) & 1:
                        k += 1
                if k + 1 < nt:
                    return False
                return affinity(203, one) >= 0
            k += 1
    return False


@njit(cache=True, nogil=True)
def join(sync, t, nt):  # pragma: no cover - compiled
    """The team handshake at the start of a region; True: run as a team, False: chunk 0 runs
    alone (its partners did not start within JOIN_CYCLES, e.g. fewer threads than chunks) and
    the others return at once. Whoever swaps GATE first decides, so no chunk waits forever."""
    if t > 0:
        while True:
            g = load_acquire(sync, GATE)
            if g < 0:
                return False  # chunk 0 went solo
            if compare_swap(sync, GATE, g, g + 1) == g:
                return True
    t0 = cycles()
    k = 0
    while True:
        g = load_acquire(sync, GATE)
        if g == nt - 1:
            return True
        if g == 0 and cycles() - t0 > JOIN_CYCLES and compare_swap(sync, GATE, 0, -1) == 0:
            return False
        k += 1
        if k < JOIN_SPINS:
            cpu_pause()
        else:
            os_sleep_us(SLEEP_US)
