"""Soft-PLC round trips and lock-step speed, measured from another process.

1. S7 and OPC UA read and write round trips of 64 bytes (median, p99) against the soft-PLC
   (`cosim plc serve plc_emulator/programs/psm.yaml` in a subprocess), side by side with the
   bare libraries in a subprocess each (python-snap7's ``Server`` over one bytearray, asyncua's
   ``Server`` with one Float[16] variable) and the ratio in the same run.
2. Lock-step co-simulation steps per second: the master (``cosim.master``) steps the PLC
   participant over S7 (1 ms communication step = 1 PSM scan, advanced by the participant)
   and the actuator FMU (fmu/actuator_fmu.py, FMI 2.0, setpoint mode) that the PSM program's
   drive outputs drive; the actuator's slide position goes back to the PLC as an input tag.
3. The RL handshake in lock-step over S7 (grid task, issue 8's path): agent steps per second
   with one write and one read per step.

Ends with one line ``BENCH s7_read_us=... s7_write_us=... opcua_read_us=... opcua_write_us=...
lockstep_steps_per_s=...`` (plus further keys). Run: ``.venv/bin/python benchmarks/plc_roundtrip.py``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import socket
import statistics
import struct
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
PSM_YAML = ROOT / "plc_emulator" / "programs" / "psm.yaml"
GRID_YAML = ROOT / "plc_emulator" / "programs" / "grid_task.yaml"

BARE_S7 = textwrap.dedent("""
    import sys, time
    from snap7.server import Server
    from snap7.type import SrvArea
    server = Server(log=False)
    server.register_area(SrvArea.DB, 1, bytearray(256))
    server.start_to("127.0.0.1", int(sys.argv[1]))
    print("ready", flush=True)
    time.sleep(3600)
""")
BARE_OPCUA = textwrap.dedent("""
    import asyncio, sys
    from asyncua import Server, ua
    async def main():
        server = Server()
        await server.init()
        server.set_endpoint(f"opc.tcp://127.0.0.1:{sys.argv[1]}")
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        idx = await server.register_namespace("urn:bench")
        var = await server.nodes.objects.add_variable(ua.NodeId("block", idx), "block",
                                                      ua.Variant([0.0] * 16, ua.VariantType.Float))
        await var.set_writable(True)
        async with server:
            print("ready", flush=True)
            await asyncio.sleep(3600)
    asyncio.run(main())
""")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextlib.contextmanager
def subprocess_server(args: list[str], ready: str, timeout_s: float = 60.0) -> Iterator[subprocess.Popen]:
    """Start a server process and wait for a line containing ``ready`` on its stdout."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT, env=env
    )
    try:
        deadline = time.monotonic() + timeout_s
        assert proc.stdout is not None
        for line in proc.stdout:
            if ready in line:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"{args} did not print {ready!r}")
        else:
            raise RuntimeError(f"{args} exited before it was ready")
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def timed(fn: Callable[[], object], n: int) -> tuple[float, float]:
    """Median and p99 of ``n`` calls, in microseconds (after 50 warm-up calls)."""
    for _ in range(50):
        fn()
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e6)
    samples.sort()
    return statistics.median(samples), samples[min(len(samples) - 1, int(0.99 * len(samples)))]


def s7_round_trips(port: int, read: tuple[int, int], write: tuple[int, int], n: int) -> dict[str, tuple]:
    import snap7

    client = snap7.Client()
    client.connect("127.0.0.1", 0, 1, port)
    payload = bytearray(struct.pack(">16f", *range(16)))
    try:
        r = timed(lambda: client.db_read(read[0], read[1], 64), n)
        w = timed(lambda: client.db_write(write[0], write[1], payload), n)
    finally:
        client.disconnect()
    return {"read": r, "write": w}


def opcua_round_trips(url: str, ns_uri: str | None, read_id: str, write_id: str, n: int) -> dict[str, tuple]:
    from asyncua import Client, ua

    async def run() -> dict[str, tuple]:
        async with Client(url) as client:
            ns = await client.get_namespace_index(ns_uri) if ns_uri else 2
            rnode, wnode = client.get_node(ua.NodeId(read_id, ns)), client.get_node(ua.NodeId(write_id, ns))
            value = ua.DataValue(ua.Variant([float(i) for i in range(16)], ua.VariantType.Float))
            loop_samples: dict[str, list[float]] = {"read": [], "write": []}
            for kind, call in (("read", rnode.read_value), ("write", lambda: wnode.write_value(value))):
                for i in range(n + 50):
                    t0 = time.perf_counter()
                    await call()
                    if i >= 50:
                        loop_samples[kind].append((time.perf_counter() - t0) * 1e6)
            out = {}
            for kind, s in loop_samples.items():
                s.sort()
                out[kind] = (statistics.median(s), s[int(0.99 * len(s))])
            return out

    return asyncio.run(run())


def lockstep_cosim(s7_port: int, steps: int) -> tuple[float, float]:
    """Steps per second of master + PLC participant (S7) + actuator FMU; and the final slide position.

    The loop of the PLC lock-step tests (cosim.plc_lockstep), at 1 ms steps against the soft-PLC
    served on ``s7_port``, with the tilt axis wired too."""
    from cosim.plc_lockstep import PlcActuatorLoop

    loop = PlcActuatorLoop(protocol="s7", plc={"address": f"127.0.0.1:{s7_port}"}, stop_time_s=steps * 1e-3,
                           step_size_s=1e-3, setpoint_m=2.0, axes=("slide", "tilt", "lift"),
                           record=["actuator.s_slide"], record_every=1000)
    sim = loop.cosimulation("plc_lockstep_bench")
    t0 = time.perf_counter()
    sim.run(progress=False)
    wall = time.perf_counter() - t0
    slide = sim.outputs().get("actuator.s_slide", float("nan"))
    return steps / wall, float(slide)


def psm_alone(port: int, steps: int) -> float:
    """Lock-step with the PSM program alone: advance one scan, read the drive outputs (2 round trips)."""
    import snap7
    from snap7.type import Area

    client = snap7.Client()
    client.connect("127.0.0.1", 0, 1, port)
    one = bytearray(struct.pack(">i", 1))
    try:
        t0 = time.perf_counter()
        for _ in range(steps):
            client.db_write(1, 0, one)
            client.read_area(Area.PA, 0, 0, 24)
        return steps / (time.perf_counter() - t0)
    finally:
        client.disconnect()


def rl_handshake(port: int, steps: int) -> float:
    """Agent steps per second on the grid task: one write (action, action_seq, advance), one read."""
    import snap7

    client = snap7.Client()
    client.connect("127.0.0.1", 0, 1, port)
    seq = struct.unpack(">i", client.db_read(100, 0, 4))[0]
    try:
        t0, done = time.perf_counter(), True
        for i in range(steps):
            seq += 1
            command = 2 if done else 1
            client.db_write(100, 0, bytearray(struct.pack(">iiiii6f", seq, 1, command, 0, i % 6, *[0.0] * 6)))
            data = client.db_read(100, 44, 84)
            assert struct.unpack_from(">i", data, 0)[0] == seq, "the PLC did not complete the step"
            done = bool(data[8] & 1)
        return steps / (time.perf_counter() - t0)
    finally:
        client.disconnect()


def realtime_scans(port: int, seconds: float) -> tuple[float, float]:
    """Scans per second and overruns (late scans, each dropping one or more periods) per second."""
    import snap7

    client = snap7.Client()
    client.connect("127.0.0.1", 0, 1, port)
    try:

        def read() -> tuple[int, int]:
            count = struct.unpack(">i", client.db_read(1, 8, 4))[0]  # sys.cycle_count
            return count, struct.unpack(">i", client.db_read(1, 24, 4))[0]  # sys.overruns

        (c0, o0), t0 = read(), time.perf_counter()
        time.sleep(seconds)
        (c1, o1), t1 = read(), time.perf_counter()
    finally:
        client.disconnect()
    scans, missed = c1 - c0, o1 - o0
    return scans / (t1 - t0), missed / (t1 - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=2000, help="round trips per figure")
    parser.add_argument("--steps", type=int, default=3000, help="co-simulation steps (1 ms each) per repeat")
    parser.add_argument("--repeats", type=int, default=3, help="throughput figures are the best of this many")
    args = parser.parse_args()
    figures: dict[str, float] = {}
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (shared machine)")
    print(f"{'':28s} {'median us':>10s} {'p99 us':>10s}")
    psm_figures(args, figures)
    grid_figure(args, figures)
    realtime_figures(figures)
    print(f"load average after: {os.getloadavg()[0]:.1f}; throughputs are the best of {args.repeats} runs")
    print(bench_line(figures))


COSIM = [sys.executable, "-m", "cosim.cli"]


def psm_figures(args: argparse.Namespace, figures: dict[str, float]) -> None:
    """S7 and OPC UA round trips against the bare libraries, and the lock-step rates of the PSM program."""
    py = sys.executable
    s7_port, ua_port, bare_s7, bare_ua = (free_port() for _ in range(4))
    soft_plc = [*COSIM, "plc", "serve", str(PSM_YAML), "--s7", f"127.0.0.1:{s7_port}",
                "--opcua", f"opc.tcp://127.0.0.1:{ua_port}"]  # fmt: skip
    with (
        subprocess_server(soft_plc, "OPC UA"),
        subprocess_server([py, "-c", BARE_S7, str(bare_s7)], "ready"),
        subprocess_server([py, "-c", BARE_OPCUA, str(bare_ua)], "ready"),
    ):
        ours = s7_round_trips(s7_port, (100, 64), (20, 0), args.n)
        peer = s7_round_trips(bare_s7, (1, 0), (1, 64), args.n)
        ua_ours = opcua_round_trips(
            f"opc.tcp://127.0.0.1:{ua_port}", "urn:dem-cosim:plc:psm", "rl.state", "hmi.recipe", args.n // 4
        )
        ua_peer = opcua_round_trips(
            f"opc.tcp://127.0.0.1:{bare_ua}", "urn:bench", "block", "block", args.n // 4
        )
        for proto, mine, bare in (("s7", ours, peer), ("opcua", ua_ours, ua_peer)):
            for kind in ("read", "write"):
                m, b = mine[kind], bare[kind]
                print(f"{proto} {kind} 64 B  soft-PLC      {m[0]:10.1f} {m[1]:10.1f}")
                print(
                    f"{proto} {kind} 64 B  bare library  {b[0]:10.1f} {b[1]:10.1f}   ratio {m[0] / b[0]:.2f}"
                )
                figures[f"{proto}_{kind}_us"] = m[0]
                figures[f"{proto}_{kind}_p99_us"] = m[1]
                figures[f"{proto}_{kind}_ratio"] = m[0] / b[0]
        figures["psm_alone_steps_per_s"] = max(psm_alone(s7_port, args.steps) for _ in range(args.repeats))
        alone = figures["psm_alone_steps_per_s"]
        print(f"lock-step, PSM program alone (advance 1 scan + read Q): {alone:.0f} steps/s")
        rate, slide = max(lockstep_cosim(s7_port, args.steps) for _ in range(args.repeats))
        figures["lockstep_steps_per_s"] = rate
        print(
            f"lock-step co-simulation (master + PLC over S7 + actuator FMU), {args.steps} steps of 1 ms: "
            f"{rate:.0f} steps/s, real-time factor {rate / 1000:.2f}; slide at {slide:.4f} m"
        )


def grid_figure(args: argparse.Namespace, figures: dict[str, float]) -> None:
    """Agent steps per second of the RL handshake (grid task) in lock-step over S7."""
    grid_port = free_port()
    with subprocess_server([*COSIM, "plc", "serve", str(GRID_YAML), "--s7", f"127.0.0.1:{grid_port}"], "S7"):
        figures["rl_agent_steps_per_s"] = max(
            rl_handshake(grid_port, args.steps) for _ in range(args.repeats)
        )
    print(f"RL handshake, grid task, lock-step over S7: {figures['rl_agent_steps_per_s']:.0f} agent steps/s")


def realtime_figures(figures: dict[str, float]) -> None:
    """Scans per second and overruns of the PSM program on the wall clock (1 ms cycle)."""
    rt_port = free_port()
    realtime_args = [*COSIM, "plc", "serve", str(PSM_YAML), "--s7", f"127.0.0.1:{rt_port}",
                     "--clock", "realtime"]  # fmt: skip
    with subprocess_server(realtime_args, "S7"):
        time.sleep(0.5)
        rate_rt, missed = realtime_scans(rt_port, 3.0)
    figures["realtime_scans_per_s"], figures["realtime_overruns_per_s"] = rate_rt, missed
    print(f"wall clock, 1 ms cycle, PSM program: {rate_rt:.0f} scans/s of 1000, {missed:.0f} overruns/s")


BENCH_KEYS = (
    "s7_read_us",
    "s7_write_us",
    "opcua_read_us",
    "opcua_write_us",
    "lockstep_steps_per_s",
    "psm_alone_steps_per_s",
    "rl_agent_steps_per_s",
    "s7_read_p99_us",
    "s7_write_p99_us",
    "opcua_read_p99_us",
    "opcua_write_p99_us",
    "s7_read_ratio",
    "opcua_read_ratio",
    "realtime_scans_per_s",
    "realtime_overruns_per_s",
)


def bench_line(figures: dict[str, float]) -> str:
    """The one ``BENCH key=value ...`` line a script reads."""
    return "BENCH " + " ".join(
        f"{k}={figures[k]:.3g}" if "ratio" in k else f"{k}={figures[k]:.0f}" for k in BENCH_KEYS
    )

if __name__ == "__main__":
    main()
