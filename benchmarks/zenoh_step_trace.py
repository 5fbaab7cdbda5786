"""One remote communication step traced end to end, master and server side (issue 2, item 7).

Stamps are ``time.perf_counter_ns()``, i.e. CLOCK_MONOTONIC, one clock for every process of
the machine, so a server's stamps line up with the master's. The stamps are taken by
wrapping the functions a step passes through (no code of the transport changes for it):

master:  step() entered -> request packed -> request published (put returned)
         -> reply received (recv returned) -> reply decoded -> step() returned
server:  step callback entered -> request decoded -> FMU set/doStep/get done -> reply packed
         -> reply sent (put returned) -> callback returned

The bare round trip (case iv of cosim_overhead.py) is stamped the same way at the points it
has: query issued, callback entered, reply sent, callback returned, reply received.

Used by ``cosim_overhead.py --trace``; the traced server runs as
``python benchmarks/zenoh_step_trace.py SERVE.yaml ENDPOINT OUT.json`` (or ``--bare``).
"""

from __future__ import annotations

import functools
import json
import os
import statistics
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

BARE_KEY = "bench/roundtrip"  # the keys of cosim_overhead.py's bare server
BARE_IN, BARE_OUT = "bench/step/trace/in", "bench/step/trace/out"
STAMPS: list[tuple[str, int]] = []
THREADS: dict[str, set[int]] = {}
CPU: dict[str, list[int]] = {}  # label -> thread CPU time (ns) of each call, time.thread_time_ns


def stamp(label: str) -> None:
    STAMPS.append((label, time.perf_counter_ns()))


def _timed_cpu(owner: Any, name: str, label: str) -> None:
    """Record the calling thread's CPU time of every call of ``owner.name`` under ``label``."""
    original = getattr(owner, name)

    @functools.wraps(original)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.thread_time_ns()
        try:
            return original(*args, **kwargs)
        finally:
            CPU.setdefault(label, []).append(time.thread_time_ns() - start)

    setattr(owner, name, wrapper)


def _thread(label: str) -> None:
    THREADS.setdefault(label, set()).add(threading.get_native_id())


def _wrap(owner: Any, name: str, before: str | None, after: str | None) -> None:
    original = getattr(owner, name)

    @functools.wraps(original)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if before:
            stamp(before)
        result = original(*args, **kwargs)
        if after:
            stamp(after)
        return result

    setattr(owner, name, wrapper)


def patch_server() -> None:
    """Stamp the server side of a step (ParticipantServer, protocol, FmuParticipant)."""
    from cosim.participants.fmu import FmuParticipant
    from cosim.transport import protocol, zenoh_server

    for name in ("_on_step", "_on_fanout_step"):  # a step of its own, or its entry of a fan-out
        original_on_step = getattr(zenoh_server.ParticipantServer, name)

        def on_step(self: Any, sample: Any, original: Callable = original_on_step) -> None:
            stamp("srv_enter")
            _thread("server callback")
            start = time.thread_time_ns()
            original(self, sample)
            CPU.setdefault("srv_callback", []).append(time.thread_time_ns() - start)
            stamp("srv_return")

        setattr(zenoh_server.ParticipantServer, name, on_step)
    _timed_cpu(zenoh_server.ParticipantServer, "step_result", "srv_participant")
    _timed_cpu(zenoh_server.ParticipantServer, "publish_reply", "srv_reply_put")
    _wrap(protocol, "unpack", None, "srv_decoded")
    _wrap(protocol, "pack", None, "srv_packed")
    _wrap(FmuParticipant, "get_outputs", None, "srv_fmu_done")
    original_call = zenoh_server.zenoh_call

    def call(fn: Callable[[], Any], *, what: str, **kwargs: Any) -> Any:
        result = original_call(fn, what=what, **kwargs)
        if what.startswith("replying"):
            stamp("srv_reply_sent")
        return result

    zenoh_server.zenoh_call = call


def patch_master() -> None:
    """Stamp the master side of a step (Cosimulation.step, RemoteParticipant, protocol)."""
    from cosim.master import Cosimulation
    from cosim.transport import fanout, protocol, zenoh_client

    _wrap(Cosimulation, "step", "m_enter", "m_return")
    _wrap(protocol, "pack", None, "m_packed")
    _wrap(protocol, "unpack", "m_received", "m_decoded")  # the reply's bytes are in hand
    original_call = zenoh_client.zenoh_call

    def call(fn: Callable[[], Any], *, what: str, **kwargs: Any) -> Any:
        result = original_call(fn, what=what, **kwargs)
        if what.startswith(("publishing a step", "publishing a fan-out step")):
            stamp("m_issued")
        return result

    zenoh_client.zenoh_call = fanout.zenoh_call = call


def bare_server(endpoint: str, out: Path) -> None:
    """The bare server of cosim_overhead.py (a get and a publication answered in zenoh's network
    thread) with stamps."""
    import signal

    import zenoh

    from cosim.transport import protocol
    from cosim.transport.session import open_session, use_runtime

    reply = protocol.pack([1, True, {"y": 0.123456789, "n_steps": 12345}])

    def on_query(query: Any) -> None:
        stamp("srv_enter")
        query.reply(query.key_expr, reply)
        stamp("srv_reply_sent")
        query.drop()
        stamp("srv_final_sent")

    def on_sample(_sample: Any) -> None:
        stamp("srv_enter")
        start = time.thread_time_ns()
        publisher.put(reply)
        CPU.setdefault("srv_callback", []).append(time.thread_time_ns() - start)
        stamp("srv_reply_sent")

    # the trace has one client: one reply key, declared up front
    use_runtime()  # the runtimes of `cosim serve`

    session = open_session(listen=[endpoint], low_latency=True)
    session.declare_queryable(BARE_KEY, zenoh.handlers.Callback(on_query, indirect=False))
    publisher = session.declare_publisher(BARE_OUT)
    session.declare_subscriber(BARE_IN, zenoh.handlers.Callback(on_sample, indirect=False))
    stopped: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stopped.append(1))
    print("bare: ready", flush=True)
    while not stopped:
        time.sleep(0.1)
    session.close()
    dump(out)


def bare_client(endpoint: str, kind: str) -> tuple[Callable[[], None], Callable[[], None]]:
    """One stamped bare round trip (``get`` or ``pubsub``) as cosim_overhead.bare_loop does it."""
    import zenoh
    from cosim_overhead import _first_reply

    from cosim.transport import protocol
    from cosim.transport.session import open_session

    session = open_session(connect=[endpoint], low_latency=True)
    payload = protocol.pack([1, 0.001, 1e-3, {"u": 0.5}])
    if kind == "get":
        querier = session.declare_querier(BARE_KEY, consolidation=zenoh.ConsolidationMode.NONE, timeout=30.0)
        while not querier.matching_status.matching:
            time.sleep(0.01)

        def one() -> None:
            stamp("m_enter")
            replies = querier.get(payload=payload)
            stamp("m_issued")
            data = replies.recv().ok.payload.to_bytes()
            stamp("m_received")
            protocol.unpack(data)
            stamp("m_decoded")
            stamp("m_return")
    else:
        subscriber = session.declare_subscriber(BARE_OUT)
        publisher = session.declare_publisher(BARE_IN)
        _first_reply(publisher, subscriber, payload)

        def one() -> None:
            stamp("m_enter")
            publisher.put(payload)
            stamp("m_issued")
            data = subscriber.recv().payload.to_bytes()
            stamp("m_received")
            protocol.unpack(data)
            stamp("m_decoded")
            stamp("m_return")

    return one, session.close


def run_trace_two(bench: Any, fmu: Path, folder: Path, steps: int = 400, fanout: bool = True) -> str:
    """The traced timeline of a step with two remote participants (a and b), as text: each event's
    median offset from the step start, in the order of those medians. Call after :func:`run_trace`
    (the master's functions are wrapped already). ``fanout=False``: a publication per participant."""
    import subprocess

    import yaml

    endpoints, procs, outs = {}, [], {}
    for name in ("a", "b"):
        spec = folder / f"trace2_{name}.yaml"
        spec.write_text(yaml.safe_dump({"name": name, "kind": "fmu", "source": str(fmu)}))
        endpoints[name], outs[name] = bench.free_endpoint(), folder / f"trace2_{name}_{fanout}.json"
        cmd = [sys.executable, __file__, str(spec), endpoints[name], str(outs[name])]
        procs.append(bench._wait_ready(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                                        text=True), bench.READY_PREFIX))
    run, close = bench.master_loop(bench.scenario_file(folder, fmu, endpoints, 2, 2 * steps + 200),
                                   fanout=fanout)
    run(100)
    STAMPS.clear()
    for _ in range(steps):
        run(1)
    master = list(STAMPS)
    close()
    bench.stop(procs)
    offsets: dict[str, list[float]] = {}
    servers = {name: _groups(load(out)[0], "srv_enter") for name, out in outs.items()}
    master_steps = _groups_all(master, "m_enter")
    for name in servers:
        servers[name] = [g for g in servers[name] if g["srv_enter"] >= master_steps[0][0][1]]
    for k, step in enumerate(master_steps):
        t0, counts = step[0][1], {}
        events = []
        for label, ns in step:
            counts[label] = counts.get(label, 0) + 1
            events.append((f"master: {LABELS[label].split(': ', 1)[1]} #{counts[label]}", ns))
        for name, callbacks in servers.items():
            if k < len(callbacks):
                shown = [label for label in SERVER_SHOWN if label in callbacks[k]]
                events += [(f"server {name}: {LABELS[label].split(': ', 1)[1]}", callbacks[k][label])
                           for label in shown]
        for label, ns in events:
            offsets.setdefault(label, []).append((ns - t0) / 1e3)
    rows = sorted(((statistics.median(v), label) for label, v in offsets.items()))
    return "\n".join(f"{label:<52}{value:8.1f}" for value, label in rows)


SERVER_SHOWN = ("srv_enter", "srv_fmu_done", "srv_reply_sent")


def _groups_all(stamps: list[tuple[str, int]], first: str) -> list[list[tuple[str, int]]]:
    """Stamps cut into groups opened by ``first``, every stamp kept (labels may repeat)."""
    groups: list[list[tuple[str, int]]] = []
    for label, ns in stamps:
        if label == first:
            groups.append([])
        if groups:
            groups[-1].append((label, ns))
    return groups


def run_trace(bench: Any, fmu: Path, folder: Path, steps: int = 400) -> str:
    """The traced timelines of one step of ours and of the two bare round trips, as text.

    ``bench``: the cosim_overhead module (its server and scenario helpers).
    """
    import subprocess

    import yaml

    spec = folder / "trace_serve.yaml"
    spec.write_text(yaml.safe_dump({"name": "a", "kind": "fmu", "source": str(fmu)}))
    ep, out = bench.free_endpoint(), folder / "trace_server.json"
    proc = bench._wait_ready(subprocess.Popen([sys.executable, __file__, str(spec), ep, str(out)],
                                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
                             bench.READY_PREFIX)
    patch_master()
    run, close = bench.master_loop(bench.scenario_file(folder, fmu, {"a": ep}, 1, 2 * steps + 200))
    run(100)
    STAMPS.clear()
    for _ in range(steps):
        run(1)
    master = list(STAMPS)
    woken = {"ours": wakeups({"master": os.getpid(), "server": proc.pid}, lambda: run(1), steps)}
    master_cpu = {"ours": thread_cpu_us(lambda: run(1), steps)}
    close()
    bench.stop([proc])
    columns = {"ours": timeline(master, load(out)[0], MASTER_ORDER)}
    server_cpu = {"ours": load_cpu(out)}
    ep, out = bench.free_endpoint(), folder / "trace_bare.json"
    proc = bench._wait_ready(subprocess.Popen([sys.executable, __file__, "--bare", ep, str(out)],
                                              stdout=subprocess.PIPE, text=True), "bare: ready")
    bare_master: dict[str, list[tuple[str, int]]] = {}
    for kind in ("pubsub", "get"):
        one, close = bare_client(ep, kind)
        for _ in range(100):
            one()
        STAMPS.clear()
        for _ in range(steps):
            one()
        bare_master[kind] = list(STAMPS)
        woken[f"bare {kind}"] = wakeups({"master": os.getpid(), "server": proc.pid}, one, steps)
        if kind == "pubsub":
            master_cpu["bare put"] = thread_cpu_us(one, steps)
        close()
    bench.stop([proc])
    server = load(out)[0]
    server_cpu["bare put"] = load_cpu(out)
    for kind, label in (("pubsub", "bare put"), ("get", "bare get")):
        first, last = bare_master[kind][0][1], bare_master[kind][-1][1]
        window = [s for s in server if first <= s[1] <= last + 10**9]
        order = [label for label in BARE_ORDER if kind == "get" or label != "srv_final_sent"]
        columns[label] = timeline(bare_master[kind], window, order)
    lines = ["thread wake-ups per step (voluntary context switches, /proc/PID/task/*/status), by thread:"]
    lines += [f"  {case:<12}{text}" for case, text in woken.items()]
    ours, bare = server_cpu["ours"], server_cpu["bare put"]
    rest = ours["srv_callback"] - ours["srv_participant"] - ours["srv_reply_put"]
    lines += ["", "thread CPU per step (medians, us, time.thread_time_ns; the trace's wrappers included):",
              f"  master step(): ours {master_cpu['ours']:.1f}, bare put/put {master_cpu['bare put']:.1f}",
              f"  server callback: ours {ours['srv_callback']:.1f} (the participant's set, doStep, get "
              f"with the transport's checks {ours['srv_participant']:.1f}, the reply's put "
              f"{ours['srv_reply_put']:.1f}, decoding, packing and the rest {rest:.1f}); bare put/put "
              f"{bare.get('srv_callback', 0.0):.1f} (its put alone)"]
    return format_timeline(columns) + "\n\n" + "\n".join(lines)


def _switches(pid: int) -> dict[str, int]:
    """Voluntary context switches of every thread of ``pid``, summed by thread name (digits dropped)."""
    counts: dict[str, int] = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            name = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip().rstrip("0123456789").rstrip("-")
            status = Path(f"/proc/{pid}/task/{tid}/status").read_text()
        except FileNotFoundError:  # the thread ended meanwhile
            continue
        line = next(row for row in status.splitlines() if row.startswith("voluntary_ctxt_switches"))
        counts[name] = counts.get(name, 0) + int(line.split()[1])
    return counts


def wakeups(pids: dict[str, int], one: Callable[[], Any], steps: int) -> str:
    """How often each process's threads went to sleep (and so were woken) per step of ``one``."""
    before = {who: _switches(pid) for who, pid in pids.items()}
    for _ in range(steps):
        one()
    parts = []
    for who, pid in pids.items():
        after = _switches(pid)
        per = {name: (n - before[who].get(name, 0)) / steps for name, n in after.items()}
        shown = ", ".join(f"{name} {v:.1f}" for name, v in sorted(per.items()) if v >= 0.05)
        parts.append(f"{who} {sum(per.values()):.1f} ({shown})")
    return "; ".join(parts)


def dump(out: Path) -> None:
    out.write_text(json.dumps({"stamps": STAMPS, "threads": {k: sorted(v) for k, v in THREADS.items()},
                               "cpu": CPU}))


def load_cpu(out: Path) -> dict[str, float]:
    """Median thread CPU (us) per call of each label a server recorded (its first 100 calls left out)."""
    cpu = json.loads(out.read_text()).get("cpu", {})
    return {label: statistics.median(v[100:] or v) / 1e3 for label, v in cpu.items() if v}


def thread_cpu_us(one: Callable[[], Any], steps: int) -> float:
    """Median CPU time (us) of the calling thread per call of ``one``."""
    times = []
    for _ in range(steps):
        start = time.thread_time_ns()
        one()
        times.append(time.thread_time_ns() - start)
    return statistics.median(times) / 1e3


def load(out: Path) -> tuple[list[tuple[str, int]], dict[str, list[int]]]:
    data = json.loads(out.read_text())
    return [tuple(s) for s in data["stamps"]], data["threads"]


def _groups(stamps: list[tuple[str, int]], first: str) -> list[dict[str, int]]:
    """Stamps cut into groups, each opened by ``first``; a label keeps its first stamp in a group."""
    groups: list[dict[str, int]] = []
    for label, ns in stamps:
        if label == first:
            groups.append({})
        if groups and label not in groups[-1]:
            groups[-1][label] = ns
    return groups


def timeline(master: list[tuple[str, int]], server: list[tuple[str, int]], order: list[str]
             ) -> dict[str, float]:
    """Median offset (us) of every stamp from its step's ``m_enter``, over the traced steps.

    The k-th traced step of the master is paired with the k-th query callback of the server
    from the first step on (the server's stamps of a step can come AFTER the master has its
    reply: a thread that sent the reply is not always the next to run).
    """
    steps = _groups(master, "m_enter")
    callbacks = [g for g in _groups(server, "srv_enter") if g["srv_enter"] >= steps[0]["m_enter"]]
    offsets: dict[str, list[float]] = {label: [] for label in order}
    for step, callback in zip(steps, callbacks, strict=False):
        both = {**step, **callback}
        if all(label in both for label in order):
            for label in order:
                offsets[label].append((both[label] - step["m_enter"]) / 1e3)
    return {label: statistics.median(v) if v else float("nan") for label, v in offsets.items()}


MASTER_ORDER = ["m_enter", "m_packed", "m_issued", "srv_enter", "srv_decoded", "srv_fmu_done", "srv_packed",
                "srv_reply_sent", "srv_return", "m_received", "m_decoded", "m_return"]
BARE_ORDER = ["m_enter", "m_issued", "srv_enter", "srv_reply_sent", "srv_final_sent", "m_received",
              "m_decoded", "m_return"]
LABELS = {"m_enter": "master: step() entered", "m_packed": "master: request packed",
          "m_issued": "master: request sent (put / get returned)", "srv_enter": "server: callback entered",
          "srv_decoded": "server: request decoded", "srv_fmu_done": "server: FMU set, doStep, get done",
          "srv_packed": "server: reply packed", "srv_reply_sent": "server: reply sent",
          "srv_final_sent": "server: final sent (query dropped)", "srv_return": "server: callback returned",
          "m_received": "master: reply received (recv returned)", "m_decoded": "master: reply decoded",
          "m_return": "master: step() returned"}


def format_timeline(columns: dict[str, dict[str, float]]) -> str:
    """Timelines side by side: each stamp's median offset from the step start, and the segment
    it closes (the time since the stamp before it in that column)."""
    order = [*MASTER_ORDER[:8], "srv_final_sent", *MASTER_ORDER[8:]]
    head = "".join(f"{name:>10}{'(+seg)':>8}" for name in columns)
    lines = [f"{'median offset from the step start, us':<44}{head}"]
    previous = dict.fromkeys(columns, 0.0)
    for label in order:
        cells = ""
        for name, values in columns.items():
            if label in values and values[label] == values[label]:  # present, not NaN
                cells += f"{values[label]:10.1f}{values[label] - previous[name]:8.1f}"
                previous[name] = values[label]
            else:
                cells += f"{'-':>10}{'':>8}"
        lines.append(f"{LABELS[label]:<44}{cells}")
    return "\n".join(lines)


if __name__ == "__main__":
    if sys.argv[1] == "--bare":
        bare_server(sys.argv[2], Path(sys.argv[3]))
    else:
        from cosim.transport.cli import serve_file
        from cosim.transport.session import use_runtime

        patch_server()
        use_runtime()  # as `cosim serve` does
        serve_file(Path(sys.argv[1]), endpoint=sys.argv[2])
        dump(Path(sys.argv[3]))
