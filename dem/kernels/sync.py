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
in (or about to enter) a futex wait, [WAITED + 8 t] and
[WAITED + 8 t + 1] the TSC cycles chunk t waited at barriers and spent in the region.
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

GATE, RESULT, SLEEPERS, EPOCH = 0, 2, 4, 8
MAX_TEAM = 16
WAITED = EPOCH + 8 * MAX_TEAM
SYNC_LEN = WAITED + 8 * MAX_TEAM
SPIN = 200  # pause iterations (~50 ns each here) before a waiting thread sleeps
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
def store_release(typingctx, arr, idx, val):
    """arr[idx] = val (int64 array) as an atomic release store."""
    def codegen(context, builder, sig, args):
        ptr = _item_ptr(context, builder, sig.args[0], args[0], args[1])
        builder.store_atomic(args[2], ptr, "release", 8)
        return context.get_dummy_value()
    return types.void(arr, types.int64, types.int64), codegen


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
    the TSC cycles it waited (the load imbalance the benchmark reports)."""
    store_seq_cst(sync, EPOCH + 8 * t, b)
    if load_acquire(sync, SLEEPERS) > 0:
        futex_wake(sync, EPOCH + 8 * t)
    t0 = cycles()
    for u in range(nt):
        if u == t:
            continue
        k = 0
        while True:
            e = load_acquire(sync, EPOCH + 8 * u)
            if e >= b:
                break
            k += 1
            if k < SPIN:
                cpu_pause()
                continue
            # announce the sleep, then look again: either the arriving chunk sees SLEEPERS > 0 and
            # wakes us, or we see its new epoch (both sides sequentially consistent)
            fetch_add(sync, SLEEPERS, 1)
            e = load_acquire(sync, EPOCH + 8 * u)
            if e < b:
                futex_wait(sync, EPOCH + 8 * u, e)  # returns at once if the epoch moved meanwhile
            fetch_add(sync, SLEEPERS, -1)
    return cycles() - t0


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
        if k < SPIN:
            cpu_pause()
        else:
            os_sleep_us(SLEEP_US)
