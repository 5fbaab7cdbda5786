"""What the co-simulation master and the zenoh transport cost per communication step (issue 2, item 7).

On the compiled lag FMU of tests/resources/lag/ (its doStep is an exp() and a few flops)
and on the same model as a pythonfmu FMU (tests/resources/pylag.py), microseconds per
communication step for:

  (i)   fmpy's own loop: setReal(u), doStep, get every output (getReal y, and getInteger
        n_steps on the compiled FMU, since the master reads every output too) on an FMU2Slave;
  (ii)  our master in-process, one FMU whose output feeds its input (one set, doStep, get);
  (iii) our master with that FMU served by `cosim serve` in another process (zenoh1), and
        with two such FMUs in two processes, coupled both ways under Jacobi (zenoh2: both steps
        in ONE fan-out publication, cosim.transport.fanout), and the same without the fan-out
        (zenoh2_sep: a publication per participant, as in session 3), for the gain in one run,
        and with the two servers on two CPUs (zenoh2_pin: `cosim serve --cpu 0` / `--cpu 1`);
        both FMUs served by ONE process (zenoh2_oneproc: `cosim serve a.yaml b.yaml`, one
        callback and one reply per step, cosim.transport.server_group; an extra figure, not part
        of zenoh_ratio); and one FMU with its server on each CPU (zenoh1_pin0, zenoh1_pin1), the
        placements of the reference get's servers (zenoh1_any: the fastest of zenoh1 and these,
        over the reference, the fastest of its placements: like for like);
  (iv)  bare zenoh round trips to another process, with payloads of a step's size, on the
        low-latency transport our steps take, answered in zenoh's network thread: a querier's
        get (rt, the issue's reference) and a publication answered by a publication (ps, what
        our steps take since session 3); and two at once to two processes (rt2, ps2: both
        requests out before either reply is awaited, as the master does): the floor of zenoh2,
        as on 2 cores the master and both servers burn CPU on every round trip; and one
        publication to two servers over one session, answered by two (fan2: the bare fan-out),
        the same with both replies from one channel (fan2_1ch), and one get both servers'
        queryables answer (fan2_get): the floor of two remotes is the fastest of these three
        (zenoh_floor2_us; zenoh_floor2_ratio: over the reference get);
        the bare get also with its server pinned to each CPU (rt_pin0, rt_pin1) and the bare
        fan-out to pinned servers (fan2_pin): the reference get is the fastest of rt, rt_pin0
        and rt_pin1 (pinning must not buy our case a slower reference);
  (v)   two served Python participants whose steps sleep 1 ms each, coupled both ways: under
        Jacobi the master overlaps their steps (~1 ms + a round trip), under Gauss-Seidel it
        cannot (~2 ms + two round trips).

Goals: (ii) at most 1.5x (i); (iii) at most 1.3x (iv), one or two remote. Figures are the
best of ``--repeats`` runs (four times as many for the short in-process cases), the cases
taking turns within each repeat
(2 shared cores: many short runs give the best figure a chance of a quiet moment; medians and
the load average are printed too). Ends with
``BENCH fmpy_us=... inproc_us=... inproc_ratio=... zenoh1_us=... zenoh2_us=... zenoh_rt_us=...
zenoh_ratio=...`` (compiled FMU; zenoh_ratio: the slower remote case over the bare get, of best
runs; _p10 and _med of 10th percentiles and medians), then zenoh_rt2_us, zenoh1_ratio,
zenoh2_over_rt2, the put/put references (zenoh_ps_us, zenoh_ps2_us, zenoh1_over_ps,
zenoh2_over_ps2), the fan-out's (zenoh2_sep_us, zenoh_fan2_us, zenoh2_over_fan2,
fanout_gain_med: zenoh2_sep over zenoh2, medians), the pinned case's (zenoh2_pin_us,
zenoh_ratio_pinned, zenoh_ratio_pinned_med, zenoh_rt_unpinned_us), the like-for-like one
remote (zenoh1_any_us, zenoh1_any_ratio, _med; zenoh_ratio_any, _med: zenoh_ratio with each case
at its fastest placement, as the reference is), the two-remote floor (zenoh_floor2_us,
zenoh_floor2_ratio, _med, zenoh2_over_floor2, _med), one server process for two
(zenoh2_oneproc_us, zenoh2_oneproc_ratio, _med) and the rest. Before it: one
step traced end to end on both sides (benchmarks/zenoh_step_trace.py), next to the two bare round
trips, and the two-remote step traced with and without the fan-out. ``--spin-us N`` adds the
remote cases with the reply polled N us before blocking (COSIM_ZENOH_SPIN_US).

    .venv/bin/python benchmarks/cosim_overhead.py [--steps 2000] [--remote-steps 200] [--repeats 25]
        [--spin-us 30]
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import select
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the test FMUs live in tests/resources/

import zenoh_step_trace  # noqa: E402
from resources.lag_fmu import build_lag_fmu  # noqa: E402

from cosim.transport.cli import READY_PREFIX  # noqa: E402

DT = 1e-3  # s, communication step
CACHE = REPO / ".cache" / "bench-fmus"
BARE_KEY = "bench/roundtrip"


def bare_keys(client: str) -> tuple[str, str]:
    """The request and reply keys of one client of the bare put/put round trip."""
    return f"bench/step/{client}/in", f"bench/step/{client}/out"


def fan_keys(client: str, server: str) -> tuple[str, str]:
    """The request key of one client of the bare fan-out, and the reply key of one server."""
    return f"bench/fan/{client}/in", f"bench/fan/{client}/{server}/out"
SLOW_STEP_S = 1e-3  # s, the step of each participant in case (v)
SERVER_PREFIX: list[str] = []  # e.g. ["nice", "-n", "5"]: how every server process here is started


# -- measurement --------------------------------------------------------------------------


def fmpy_loop(fmu: Path) -> tuple[Callable[[int], float], Callable[[], None]]:
    """(i) fmpy's own loop on an FMU2Slave: set u, doStep, get every output (as the master does)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr["K"]], [0.5])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    state = {"t": 0.0, "y": 1.0}
    u_ref, y_ref = [vr["u"]], [vr["y"]]
    int_outputs = [v.valueReference for v in md.modelVariables
                   if v.causality == "output" and v.type == "Integer"]  # the compiled FMU's n_steps

    def run(n: int) -> float:
        t, y = state["t"], state["y"]
        start = time.perf_counter()
        for _ in range(n):
            slave.setReal(u_ref, [y])
            slave.doStep(t, DT)
            y = slave.getReal(y_ref)[0]
            if int_outputs:
                slave.getInteger(int_outputs)
            t += DT
        elapsed = time.perf_counter() - start
        state["t"], state["y"] = t, y
        return elapsed

    def close() -> None:
        slave.terminate()
        slave.freeInstance()

    return run, close


def write_scenario(folder: Path, name: str, participants: list[dict], connections: list[dict], steps: int,
                   algorithm: str = "jacobi") -> Path:
    """A scenario file long enough for ``steps`` steps, without recording."""
    data = {"name": name, "start_time": 0.0, "stop_time": DT * (steps + 10), "step_size": DT,
            "algorithm": algorithm, "participants": participants, "connections": connections}
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def scenario_file(folder: Path, fmu: Path, remote: dict[str, str], n_participants: int, steps: int) -> Path:
    """One FMU fed back by its own output, or two FMUs coupled both ways; some served over zenoh."""
    participants = []
    for name in ["a", "b"][:n_participants]:
        spec = {"name": name, "kind": "fmu", "source": str(fmu), "parameters": {"K": 0.5}}
        if name in remote:
            spec["transport"] = {"kind": "zenoh", "endpoint": remote[name], "timeout_s": 30.0}
        participants.append(spec)
    connections = ([{"from": "a.y", "to": "a.u"}] if n_participants == 1
                   else [{"from": "a.y", "to": "b.u"}, {"from": "b.y", "to": "a.u"}])
    name = f"overhead_{n_participants}_{len(remote)}"
    return write_scenario(folder, name, participants, connections, steps)


def master_loop(path: Path, fanout: bool = True, spin_us: float = 0.0
                ) -> tuple[Callable[[int], float], Callable[[], None]]:
    """(ii)/(iii) our master, stepping a scenario without recorders; ``fanout=False``: its remote
    participants step with a publication each (no fan-out group), as in session 3; ``spin_us``:
    they poll that long for a step's reply before blocking (COSIM_ZENOH_SPIN_US)."""
    from unittest import mock

    from cosim.master import Cosimulation

    with contextlib.nullcontext() if fanout else mock.patch("cosim.master._fanout_group", return_value=None):
        sim = Cosimulation.from_file(path)
    for participant in sim.participants.values():
        if hasattr(participant, "spin_s"):
            participant.spin_s = spin_us * 1e-6
    sim.reset()

    def run(n: int) -> float:
        step = sim.step
        start = time.perf_counter()
        for _ in range(n):
            step()
        return time.perf_counter() - start

    return run, sim.close


def serve(folder: Path, fmu: Path, name: str, endpoint: str, cpu: int | None = None) -> subprocess.Popen:
    """`cosim serve` of one lag FMU in another process (on CPU ``cpu``, if given); returns once it
    is ready."""
    return serve_spec(folder, {"name": name, "kind": "fmu", "source": str(fmu)}, endpoint, cpu)


def serve_several(folder: Path, fmu: Path, names: list[str], endpoint: str) -> subprocess.Popen:
    """ONE `cosim serve a.yaml b.yaml` of a lag FMU per name (cosim.transport.server_group)."""
    paths = []
    for name in names:
        paths.append(folder / f"serve_one_{name}.yaml")
        paths[-1].write_text(yaml.safe_dump({"name": name, "kind": "fmu", "source": str(fmu)}))
    cmd = [*SERVER_PREFIX, sys.executable, "-m", "cosim.cli", "serve", *map(str, paths),
           "--endpoint", endpoint]
    return _wait_ready(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
                       READY_PREFIX)


def serve_spec(folder: Path, spec: dict, endpoint: str, cpu: int | None = None) -> subprocess.Popen:
    """`cosim serve` of one participant spec in another process; returns once it is ready."""
    path = folder / f"serve_{spec['name']}.yaml"
    path.write_text(yaml.safe_dump(spec))
    cmd = [*SERVER_PREFIX, sys.executable, "-m", "cosim.cli", "serve", str(path), "--endpoint", endpoint]
    cmd += ["--cpu", str(cpu)] if cpu is not None else []
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return _wait_ready(proc, READY_PREFIX)


def _wait_ready(proc: subprocess.Popen, prefix: str, timeout_s: float = 120.0) -> subprocess.Popen:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        if select.select([proc.stdout], [], [], 0.1)[0] and proc.stdout.readline().startswith(prefix):
            return proc
    proc.kill()
    raise RuntimeError(f"{proc.args} did not get ready")


def stop(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        proc.send_signal(signal.SIGTERM)
    for proc in procs:
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()


# -- (iv) the bare round trip -------------------------------------------------------------


def pinned_cpus() -> list[int]:
    """Two CPUs to put two servers on (``cosim serve --cpu``), or none on a one-CPU machine."""
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[:2] if len(cpus) > 1 else []


def start_bare_server(endpoint: str, cpu: int | None = None) -> subprocess.Popen:
    """A bare server (:func:`bare_server`) in another process, on CPU ``cpu`` if given."""
    cmd = [*SERVER_PREFIX, sys.executable, __file__, "--bare-server", endpoint]
    cmd += ["--bare-cpu", str(cpu)] if cpu is not None else []
    return _wait_ready(subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True), "bare: ready")


def start_work_server(endpoint: str) -> subprocess.Popen:
    """A bare server that answers a publication after zenoh_knobs.WORK_US of its CPU (the CPU our
    server's step spends beyond its reply's put), in another process: zenoh plus a step's work."""
    import zenoh_knobs

    cmd = [*SERVER_PREFIX, sys.executable, str(REPO / "benchmarks" / "zenoh_knobs.py"), "--session-server",
           endpoint, "--work-us", str(zenoh_knobs.WORK_US)]
    return _wait_ready(subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True), "bare: ready")


def bare_server(endpoint: str) -> None:
    """Answers a get and a publication with a reply of a step reply's size: zenoh and nothing else,
    on the low-latency transport our servers use and in zenoh's network thread (no hop to a Python
    thread), so that the reference is as fast as zenoh gets here."""
    import zenoh

    from cosim.transport import protocol
    from cosim.transport.session import open_session, use_runtime

    reply = protocol.pack([1, True, {"y": 0.123456789, "n_steps": 12345}])
    use_runtime()  # the runtimes of `cosim serve`: the reference gets every knob ours gets
    session = open_session(listen=[endpoint], low_latency=True)
    session.declare_queryable(BARE_KEY, zenoh.handlers.Callback(lambda q: q.reply(q.key_expr, reply),
                                                                 indirect=False))
    publishers: dict[str, zenoh.Publisher] = {}  # one per client, as our server has one per run

    def on_request(sample: zenoh.Sample) -> None:
        client = str(sample.key_expr).split("/")[2]
        publisher = publishers.get(client)
        if publisher is None:
            publisher = publishers[client] = session.declare_publisher(bare_keys(client)[1])
        publisher.put(reply)

    session.declare_subscriber(bare_keys("*")[0], zenoh.handlers.Callback(on_request, indirect=False))
    server = server_id(endpoint)

    def on_fan(sample: zenoh.Sample) -> None:  # a fan-out: the same reply, on this server's key
        client = "fan-" + str(sample.key_expr).split("/")[2]
        publisher = publishers.get(client)
        if publisher is None:
            publisher = publishers[client] = session.declare_publisher(fan_keys(client[4:], server)[1])
        publisher.put(reply)

    session.declare_subscriber(fan_keys("*", server)[0], zenoh.handlers.Callback(on_fan, indirect=False))
    stopped = []
    signal.signal(signal.SIGTERM, lambda *_: stopped.append(1))
    print("bare: ready", flush=True)
    while not stopped:
        time.sleep(0.1)
    session.close()


def bare_loop(endpoints: list[str], kind: str = "get") -> tuple[Callable[[int], float], Callable[[], None]]:
    """(iv) bare round trips to bare servers, one session each (as one RemoteParticipant each):
    with two, both requests go out before either reply is awaited, as the master does.

    ``kind``: ``get``, a querier's get and the reply from its channel (the issue's reference);
    ``pubsub``, a publication and the reply publication from a subscriber's channel (what our
    steps take); ``fanout``, one publication over one session connected to every server, each
    reply from a subscriber's channel of its own (what our fan-out steps take)."""
    import zenoh

    from cosim.transport import protocol
    from cosim.transport.session import open_session

    if kind in ("fanout", "fanout1", "getfan"):
        sessions = [open_session(connect=endpoints, low_latency=True)]
    else:
        sessions = [open_session(connect=[endpoint], low_latency=True)
                    for endpoint in endpoints]
    payload = protocol.pack([1, 0.001, DT, {"u": 0.5}])
    if kind == "fanout":
        session, client = sessions[0], f"{os.getpid()}-{id(sessions[0])}"
        replies = [session.declare_subscriber(fan_keys(client, server_id(ep))[1]) for ep in endpoints]
        publisher = session.declare_publisher(fan_keys(client, "*")[0])
        _wait_matching([publisher])
        for subscriber in replies:
            _first_reply(publisher, subscriber, payload)

        def one() -> None:
            publisher.put(payload)
            for subscriber in replies:
                protocol.unpack(subscriber.recv().payload.to_bytes())
    elif kind == "fanout1":  # the same, both replies from ONE subscriber's channel, in arrival order
        session, client = sessions[0], f"{os.getpid()}-{id(sessions[0])}-1"
        channel = session.declare_subscriber(fan_keys(client, "*")[1])
        publisher = session.declare_publisher(fan_keys(client, "*")[0])
        _wait_matching([publisher])
        _first_reply(publisher, channel, payload)

        def one() -> None:
            publisher.put(payload)
            for _ in endpoints:
                protocol.unpack(channel.recv().payload.to_bytes())
    elif kind == "getfan":  # one get on the key every server's queryable answers: a reply from each
        querier = sessions[0].declare_querier(BARE_KEY, consolidation=zenoh.ConsolidationMode.NONE,
                                              timeout=30.0)
        _wait_matching([querier])
        time.sleep(0.2)  # the matching status turns true at the first server; wait for the others too

        def one() -> None:
            replies = querier.get(payload=payload)
            for _ in endpoints:
                protocol.unpack(replies.recv().ok.payload.to_bytes())
    elif kind == "get":
        queriers = [s.declare_querier(BARE_KEY, consolidation=zenoh.ConsolidationMode.NONE, timeout=30.0)
                    for s in sessions]
        _wait_matching(queriers)

        def one() -> None:
            pending = [querier.get(payload=payload) for querier in queriers]
            for replies in pending:
                protocol.unpack(replies.recv().ok.payload.to_bytes())
    else:
        keys = [bare_keys(f"{os.getpid()}-{id(s)}") for s in sessions]
        subscribers = [s.declare_subscriber(out_key) for s, (_, out_key) in zip(sessions, keys, strict=True)]
        publishers = [s.declare_publisher(in_key) for s, (in_key, _) in zip(sessions, keys, strict=True)]
        _wait_matching(publishers)
        for publisher, subscriber in zip(publishers, subscribers, strict=True):
            _first_reply(publisher, subscriber, payload)

        def one() -> None:
            for publisher in publishers:
                publisher.put(payload)
            for subscriber in subscribers:
                protocol.unpack(subscriber.recv().payload.to_bytes())

    def run(n: int) -> float:
        start = time.perf_counter()
        for _ in range(n):
            one()
        return time.perf_counter() - start

    def close() -> None:
        for session in sessions:
            session.close()

    return run, close


def _first_reply(publisher: Any, subscriber: Any, payload: bytes, timeout_s: float = 30.0) -> None:
    """Publish until a reply comes (the server declares its reply publisher at the first request,
    and it matches our subscriber a moment later), then drop what else came."""
    deadline = time.monotonic() + timeout_s
    while True:
        publisher.put(payload)
        time.sleep(0.05)
        if subscriber.try_recv() is not None:
            break
        if time.monotonic() > deadline:
            raise RuntimeError(f"no reply from the bare server within {timeout_s:g} s")
    time.sleep(0.1)
    while subscriber.try_recv() is not None:
        pass


def _wait_matching(declared: list) -> None:
    for item in declared:
        while not item.matching_status.matching:
            time.sleep(0.01)


# -- the whole benchmark --------------------------------------------------------------------


ENDPOINT_KIND = "tcp"  # "unixsock": every server of this run listens on a Unix socket instead


def server_id(endpoint: str) -> str:
    """A key chunk naming a server: its port, or its socket file's name."""
    if endpoint.startswith("unixsock-stream/"):
        return endpoint.rsplit("/", 1)[1].split(".")[0]
    return endpoint.rsplit(":", 1)[1]


def free_endpoint() -> str:
    import socket

    if ENDPOINT_KIND == "unixsock":
        path = tempfile.mktemp(prefix="zk", suffix=".sock", dir="/tmp")  # noqa: S306 - zenoh creates it
        return f"unixsock-stream/{path}"
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


Figure = tuple[float, float, float]
"""Microseconds per step: best run, median run, and the 10th percentile of single steps."""


def interleaved(cases: dict[str, tuple[Callable[[int], float], int]], repeats: int, desc: str,
                per_step: bool = False) -> dict[str, Figure]:
    """Microseconds per step of each case over ``repeats`` runs; the cases take turns within each
    repeat, so that a change of load on the shared machine hits them all alike.

    ``per_step`` times every step on its own (for round trips of 100 us and more, where the
    timer costs nothing): the 10th percentile of single steps estimates the cost on a quiet
    machine better than any whole run can while others compete for the 2 cores.
    """
    from tqdm import tqdm

    for run, steps in cases.values():
        run(max(50, steps // 20))  # warm-up: first calls, caches, connections
    runs: dict[str, list[float]] = {name: [] for name in cases}
    singles: dict[str, list[float]] = {name: [] for name in cases}
    for _ in tqdm(range(repeats), desc=desc, unit="repeat"):
        for name, (run, steps) in cases.items():
            if per_step:
                times = [run(1) * 1e6 for _ in range(steps)]
                singles[name] += times
                runs[name].append(sum(times) / steps)
            else:
                runs[name].append(run(steps) / steps * 1e6)
    return {name: (min(v), statistics.median(v),
                   statistics.quantiles(singles[name], n=10)[0] if singles[name] else math.nan)
            for name, v in runs.items()}


def measure_fmu(fmu: Path, folder: Path, args: argparse.Namespace, label: str,
                bare: dict[str, Callable[[int], float]]) -> dict[str, Figure]:
    """Every case on one FMU, servers of the remote cases all up at once."""
    local_steps = args.steps * (args.repeats + 1)
    remote_steps = args.remote_steps * (args.repeats + 1)
    with contextlib.ExitStack() as stack:
        run_fmpy, close = fmpy_loop(fmu)
        stack.callback(close)
        run_inproc, close = master_loop(scenario_file(folder, fmu, {}, 1, local_steps))
        stack.callback(close)
        remote_runs = {}
        cases = [("zenoh1", ["a"]), ("zenoh2", ["a", "b"]), ("zenoh2_sep", ["a", "b"])]
        cases += [("zenoh2_oneproc", ["a", "b"])]
        if pinned_cpus():
            cases += [("zenoh2_pin", ["a", "b"])]
            cases += [(f"zenoh1_pin{k}", ["a"]) for k in range(len(pinned_cpus()))]
        if args.spin_us:
            cases += [("zenoh1_spin", ["a"]), ("zenoh2_spin", ["a", "b"])]
        for case, names in cases:
            if case == "zenoh2_oneproc":  # both from ONE `cosim serve a.yaml b.yaml`, one endpoint
                endpoint = free_endpoint()
                endpoints = dict.fromkeys(names, endpoint)
                procs = [serve_several(folder, fmu, names, endpoint)]
            else:
                endpoints = {name: free_endpoint() for name in names}
                cpus = (pinned_cpus() if case.endswith("_pin") else [pinned_cpus()[int(case[-1])]]
                        if case.startswith("zenoh1_pin") else [None] * len(names))
                procs = [serve(folder, fmu, name, ep, cpu)
                         for (name, ep), cpu in zip(endpoints.items(), cpus, strict=True)]
            stack.callback(stop, procs)
            run, close = master_loop(scenario_file(folder, fmu, endpoints, len(names), remote_steps),
                                     fanout=case != "zenoh2_sep",
                                     spin_us=args.spin_us if case.endswith("_spin") else 0.0)
            stack.callback(close)
            remote_runs[case] = run
        # In-process runs are short: four times the repeats cost little and find quieter moments.
        local = interleaved({"fmpy": (run_fmpy, args.steps), "inproc": (run_inproc, args.steps)},
                            4 * args.repeats, f"{label}, in-process")
        remote = interleaved({**{case: (run, args.remote_steps) for case, run in remote_runs.items()},
                              **{case: (run, args.remote_steps) for case, run in bare.items()}},
                             args.repeats, f"{label}, over zenoh",
                             per_step=True)
        return {**local, **remote}


def slow_pair(folder: Path, args: argparse.Namespace) -> dict[str, Figure]:
    """(v) two remote participants whose steps take SLOW_STEP_S each, coupled both ways:
    Jacobi overlaps the two steps, Gauss-Seidel by its nature cannot. (One server serves one
    run at a time, so each algorithm gets its own pair of servers.)"""
    source = f"{REPO / 'tests' / 'transport' / 'lag_participant.py'}:make_lag"
    steps = max(20, args.remote_steps // 10)
    with contextlib.ExitStack() as stack:
        cases = {}
        for algorithm in ("jacobi", "gauss-seidel"):
            endpoints = {"a": free_endpoint(), "b": free_endpoint()}
            for name, endpoint in endpoints.items():
                spec = {"name": name, "kind": "python", "source": source,
                        "options": {"sleep_at_s": 0.0, "sleep_s": SLOW_STEP_S}}
                served = folder / algorithm
                served.mkdir(exist_ok=True)
                stack.callback(stop, [serve_spec(served, spec, endpoint)])
            participants = [{"name": name, "kind": "python", "source": source,
                             "transport": {"kind": "zenoh", "endpoint": endpoint, "timeout_s": 30.0}}
                            for name, endpoint in endpoints.items()]
            path = write_scenario(folder, f"slow_pair_{algorithm}", participants,
                                  [{"from": "a.y", "to": "b.u"}, {"from": "b.y", "to": "a.u"}],
                                  steps * (args.repeats + 1), algorithm)
            run, close = master_loop(path)
            stack.callback(close)
            cases[algorithm] = (run, steps)
        return interleaved(cases, args.repeats, "slow pair")


def profile_master(fmu: Path, folder: Path, steps: int) -> str:
    """The top of a cProfile of the in-process master: where its per-step time goes."""
    import cProfile
    import io
    import pstats

    run, close = master_loop(scenario_file(folder, fmu, {}, 1, steps + 100))
    profiler = cProfile.Profile()
    profiler.enable()
    run(steps)
    profiler.disable()
    close()
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(12)
    return "\n".join(line for line in text.getvalue().splitlines() if line.strip())[:4000]


def uptime_text() -> str:
    """The clock and the 1, 5 and 15 min load averages, as `uptime` prints them."""
    one, five, fifteen = os.getloadavg()
    return f"{time.strftime('%H:%M:%S')} load average {one:.2f}, {five:.2f}, {fifteen:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per in-process run")
    parser.add_argument("--remote-steps", type=int, default=200, help="steps per run over zenoh")
    parser.add_argument("--repeats", type=int, default=25, help="runs per figure (best and median)")
    parser.add_argument("--profile", action="store_true", help="print a profile of the in-process master")
    parser.add_argument("--spin-us", type=float, default=0.0,
                        help="also run the remote cases polling this long for a reply before blocking")
    parser.add_argument("--bare-server", metavar="ENDPOINT", help=argparse.SUPPRESS)
    parser.add_argument("--bare-cpu", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.bare_server:
        if args.bare_cpu is not None:  # as `cosim serve --cpu` does, before zenoh starts its threads
            os.sched_setaffinity(0, {args.bare_cpu})
        bare_server(args.bare_server)
        return

    from cosim.build import build_fmu_from_script

    fmus = {"compiled": build_lag_fmu(CACHE),
            "pythonfmu": build_fmu_from_script(REPO / "tests" / "resources" / "pylag.py")}
    load_before = os.getloadavg()[0]
    uptime_before = uptime_text()
    results: dict[str, dict[str, Figure]] = {}
    with tempfile.TemporaryDirectory(prefix="cosim_overhead_") as tmp, contextlib.ExitStack() as stack:
        endpoints = [free_endpoint(), free_endpoint()]
        pinned = {cpu: free_endpoint() for cpu in pinned_cpus()}  # bare servers on one CPU each
        procs = [start_bare_server(endpoint) for endpoint in endpoints]
        procs += [start_bare_server(endpoint, cpu) for cpu, endpoint in pinned.items()]
        work_eps = [free_endpoint(), free_endpoint()]  # bare servers that spend a step's CPU first
        procs += [start_work_server(endpoint) for endpoint in work_eps]
        stack.callback(stop, procs)
        bare = {}
        bare_cases = [("rt", endpoints[:1], "get"), ("rt2", endpoints, "get"),
                      ("ps", endpoints[:1], "pubsub"), ("ps2", endpoints, "pubsub"),
                      ("fan2", endpoints, "fanout"), ("fan2_1ch", endpoints, "fanout1"),
                      ("fan2_get", endpoints, "getfan")]
        if pinned:  # the reference is the fastest get: pinned or not
            bare_cases += [(f"rt_pin{k}", [ep], "get") for k, ep in enumerate(pinned.values())]
            bare_cases += [("fan2_pin", list(pinned.values()), "fanout")]
        bare_cases += [("work1", work_eps[:1], "fanout"), ("work2", work_eps, "fanout")]
        for case, eps, kind in bare_cases:
            bare[case], close = bare_loop(eps, kind)
            stack.callback(close)
        for kind, fmu in fmus.items():
            results[kind] = measure_fmu(fmu, Path(tmp), args, kind, bare)
        slow = slow_pair(Path(tmp), args)
        profile = profile_master(fmus["compiled"], Path(tmp), args.steps) if args.profile else ""
        load_after = os.getloadavg()[0]
        uptime_after = uptime_text()
        # last: it wraps functions of the master for good
        trace = zenoh_step_trace.run_trace(sys.modules[__name__], fmus["compiled"], Path(tmp))
        for fanout, how in ((True, "one fan-out publication"), (False, "a publication each, no fan-out")):
            trace += (f"\n\nthe same with two remote participants (a, b), {how}; median offsets in their "
                      "order, us:\n" + zenoh_step_trace.run_trace_two(sys.modules[__name__], fmus["compiled"],
                                                                      Path(tmp), fanout=fanout))
    print(f"uptime at the start: {uptime_before}; after the measurements: {uptime_after}")
    report(results, slow, args, (load_before, load_after), profile, trace)


def report(results: dict[str, dict[str, Figure]], slow: dict[str, Figure], args: argparse.Namespace,
           load: tuple[float, float], profile: str, trace: str) -> None:
    """Print the table, the ratios against the goals, and the BENCH line."""
    kinds = list(results)
    print(f"\nmicroseconds per communication step: best / median run ({4 * args.repeats} runs of "
          f"{args.steps} steps in-process, {args.repeats} of {args.remote_steps} over zenoh) "
          f"[10th percentile of single steps]; dt = {DT} s")
    print(f"{'case':<34}{'compiled':>28}{'pythonfmu':>28}")
    labels = {"fmpy": "(i) fmpy loop set/doStep/get", "inproc": "(ii) master, in-process",
              "zenoh1": "(iii) master, 1 FMU over zenoh", "zenoh2": "(iii) master, 2 FMUs over zenoh",
              "zenoh2_sep": "(iii) 2 FMUs, no fan-out",
              "zenoh1_spin": "(iii) 1 FMU, reply polled first", "zenoh2_spin": "(iii) 2 FMUs, polled first",
              "rt": "(iv) bare zenoh get round trip", "rt2": "(iv) 2 bare round trips at once",
              "ps": "(iv) bare put/put round trip", "ps2": "(iv) 2 bare put/put at once",
              "fan2": "(iv) bare fan-out to 2",
              "fan2_1ch": "(iv) bare fan-out, 1 reply channel", "fan2_get": "(iv) bare fan-out, 1 get",
              "zenoh2_oneproc": "(iii) 2 FMUs, ONE server process",
              "zenoh1_pin0": "(iii) 1 FMU, server on CPU 0", "zenoh1_pin1": "(iii) 1 FMU, server on CPU 1",
              "zenoh2_pin": "(iii) 2 FMUs, servers on 2 CPUs", "rt_pin0": "(iv) bare get, server on CPU 0",
              "rt_pin1": "(iv) bare get, server on CPU 1", "fan2_pin": "(iv) bare fan-out, 2 CPUs",
              "work1": "(iv) bare put/put + a step's CPU", "work2": "(iv) bare fan-out + a step's CPU"}
    for case, label in labels.items():
        if case not in results[kinds[0]]:
            continue
        cells = ""
        for kind in kinds:
            best, median, p10 = results[kind][case]
            tail = f" [{p10:6.1f}]" if not math.isnan(p10) else " " * 9
            cells += f"{best:>10.2f} /{median:>7.2f}{tail}"
        print(f"{label:<34}{cells}")
    print(f"load average (1 min) before/after: {load[0]:.1f} / {load[1]:.1f} on {os.cpu_count()} cores")
    c = {case: v[0] for case, v in results["compiled"].items()}
    m = {case: v[1] for case, v in results["compiled"].items()}
    q = {case: v[2] for case, v in results["compiled"].items()}
    for figures in (c, m, q):  # the reference: the fastest bare get, its server pinned or not
        figures["rt_unpinned"] = figures["rt"]
        figures["rt"] = min(v for case, v in figures.items() if case == "rt" or case.startswith("rt_pin"))
        # ours over the same placements as that reference: unpinned, or its server on either CPU
        figures["zenoh1_any"] = min(v for case, v in figures.items() if case == "zenoh1" or
                                    case.startswith("zenoh1_pin"))
        # the floor of two remotes: the fastest bare pattern of one request to two server processes
        figures["floor2"] = min(figures[case] for case in ("fan2", "fan2_1ch", "fan2_get"))
    pin = "zenoh2_pin" if "zenoh2_pin" in c else "zenoh2"
    p = {case: v[0] for case, v in results["pythonfmu"].items()}
    inproc_ratio = c["inproc"] / c["fmpy"]
    zenoh_ratio = max(c["zenoh1"], c["zenoh2"]) / c["rt"]
    zenoh_ratio_p10 = max(q["zenoh1"], q["zenoh2"]) / q["rt"]
    zenoh_ratio_med = max(m["zenoh1"], m["zenoh2"]) / m["rt"]
    print(f"\nin-process / fmpy loop: compiled {inproc_ratio:.2f}x, pythonfmu {p['inproc'] / p['fmpy']:.2f}x "
          f"(goal <= 1.5x); master overhead {c['inproc'] - c['fmpy']:.2f} us/step")
    print("over zenoh (compiled), best run / median run / 10th percentiles; the bare get is the fastest "
          f"of its server pinned to a CPU or not ({c['rt']:.1f} us best; unpinned {c['rt_unpinned']:.1f}):")
    for case, ref, what in (("zenoh1", "rt", "1 remote over the bare get (the goal, <= 1.3x)"),
                            ("zenoh2", "rt", "2 remotes over the bare get (the goal, <= 1.3x)"),
                            ("zenoh1", "ps", "1 remote over the bare put/put (what a step takes)"),
                            ("zenoh2", "rt2", "2 remotes over 2 bare gets at once"),
                            ("zenoh2", "ps2", "2 remotes over 2 bare put/put at once"),
                            ("zenoh2", "fan2", "2 remotes over the bare fan-out (their floor)"),
                            ("zenoh2_sep", "zenoh2", "2 remotes without the fan-out over with it"),
                            (pin, "rt", "2 remotes, servers on 2 CPUs, over the bare get"),
                            ("zenoh1_any", "rt", "1 remote (fastest placement) over the bare get (same)"),
                            ("floor2", "rt", "the two-remote floor over one bare get"),
                            ("zenoh2", "floor2", "2 remotes (2 processes) over their floor"),
                            ("zenoh2_oneproc", "rt", "2 remotes in ONE server process over the bare get"),
                            ("zenoh2_oneproc", "zenoh2", "2 remotes in one process over in two"),
                            ("work1", "rt", "bare put/put + a step's CPU over the bare get"),
                            ("work2", "rt", "bare fan-out + a step's CPU over the bare get"),
                            ("zenoh1", "work1", "1 remote over bare + a step's CPU"),
                            ("zenoh2", "work2", "2 remotes over bare fan-out + a step's CPU")):
        print(f"  {what:<54}{c[case] / c[ref]:6.2f}x {m[case] / m[ref]:6.2f}x {q[case] / q[ref]:6.2f}x")
    floor = min(("fan2", "fan2_1ch", "fan2_get"), key=lambda case: m[case])
    print(f"  the two-remote floor: one request to two bare server processes, no framework, the fastest of "
          f"one put answered on a channel per server, one put answered on one channel, one get both answer "
          f"(by median: {labels[floor][5:]}): {c['floor2']:.1f} / {m['floor2']:.1f} / {q['floor2']:.1f} us "
          f"= {c['floor2'] / c['rt']:.2f}x / {m['floor2'] / m['rt']:.2f}x / {q['floor2'] / q['rt']:.2f}x "
          "one bare get (goal of two remotes: 1.3x)")
    print(f"  two bare put/put at once cost {m['ps2'] / m['ps']:.2f}x one (medians) on {os.cpu_count()} "
          f"cores, where 3 processes (master and 2 servers) each burn CPU on every round trip")
    if "zenoh1_spin" in c:
        print(f"  reply polled {args.spin_us:g} us before blocking, over blocking at once: 1 remote "
              f"{m['zenoh1_spin'] / m['zenoh1']:.2f}x, 2 remotes {m['zenoh2_spin'] / m['zenoh2']:.2f}x "
              "(medians)")
    print(f"(v) two remote participants stepping {SLOW_STEP_S * 1e3:g} ms each: Jacobi (pipelined) "
          f"{slow['jacobi'][0]:.0f} us, Gauss-Seidel (one after the other) {slow['gauss-seidel'][0]:.0f} us "
          f"per step")
    print("\none step over zenoh traced (compiled FMU, medians of 400 steps, perf_counter_ns on one clock "
          "for all processes):\n" + trace)
    if profile:
        print("\nprofile of the in-process master (compiled FMU):\n" + profile)
    print(f"BENCH fmpy_us={c['fmpy']:.2f} inproc_us={c['inproc']:.2f} inproc_ratio={inproc_ratio:.2f} "
          f"zenoh1_us={c['zenoh1']:.1f} zenoh2_us={c['zenoh2']:.1f} zenoh_rt_us={c['rt']:.1f} "
          f"zenoh_ratio={zenoh_ratio:.2f} zenoh_ratio_p10={zenoh_ratio_p10:.2f} "
          f"zenoh_ratio_med={zenoh_ratio_med:.2f} zenoh_rt2_us={c['rt2']:.1f} "
          f"zenoh1_ratio={c['zenoh1'] / c['rt']:.2f} zenoh2_over_rt2={c['zenoh2'] / c['rt2']:.2f} "
          f"zenoh_ps_us={c['ps']:.1f} zenoh_ps2_us={c['ps2']:.1f} zenoh1_over_ps={c['zenoh1'] / c['ps']:.2f} "
          f"zenoh2_over_ps2={c['zenoh2'] / c['ps2']:.2f} zenoh2_sep_us={c['zenoh2_sep']:.1f} "
          f"zenoh_fan2_us={c['fan2']:.1f} zenoh2_over_fan2={c['zenoh2'] / c['fan2']:.2f} "
          f"fanout_gain_med={m['zenoh2_sep'] / m['zenoh2']:.2f} "
          f"zenoh2_pin_us={c[pin]:.1f} zenoh_ratio_pinned={max(c['zenoh1'], c[pin]) / c['rt']:.2f} "
          f"zenoh_ratio_pinned_med={max(m['zenoh1'], m[pin]) / m['rt']:.2f} "
          f"zenoh_rt_unpinned_us={c['rt_unpinned']:.1f} "
          f"zenoh1_ratio_med={m['zenoh1'] / m['rt']:.2f} zenoh1_any_us={c['zenoh1_any']:.1f} "
          f"zenoh1_any_ratio={c['zenoh1_any'] / c['rt']:.2f} "
          f"zenoh_ratio_any={max(c['zenoh1_any'], min(c['zenoh2'], c[pin])) / c['rt']:.2f} "
          f"zenoh_ratio_any_med={max(m['zenoh1_any'], min(m['zenoh2'], m[pin])) / m['rt']:.2f} "
          f"zenoh1_any_ratio_med={m['zenoh1_any'] / m['rt']:.2f} "
          f"zenoh_floor2_us={c['floor2']:.1f} zenoh_floor2_ratio={c['floor2'] / c['rt']:.2f} "
          f"zenoh_floor2_ratio_med={m['floor2'] / m['rt']:.2f} "
          f"zenoh2_over_floor2={c['zenoh2'] / c['floor2']:.2f} "
          f"zenoh2_over_floor2_med={m['zenoh2'] / m['floor2']:.2f} "
          f"zenoh2_oneproc_us={c['zenoh2_oneproc']:.1f} "
          f"zenoh2_oneproc_ratio={c['zenoh2_oneproc'] / c['rt']:.2f} "
          f"zenoh2_oneproc_ratio_med={m['zenoh2_oneproc'] / m['rt']:.2f} "
          f"zenoh_work1_us={c['work1']:.1f} zenoh_work2_us={c['work2']:.1f} "
          f"zenoh_work2_ratio_med={m['work2'] / m['rt']:.2f} "
          f"zenoh1_over_work1_med={m['zenoh1'] / m['work1']:.2f} "
          f"zenoh2_over_work2_med={m['zenoh2'] / m['work2']:.2f} "
          f"py_fmpy_us={p['fmpy']:.2f} py_inproc_us={p['inproc']:.2f} py_zenoh1_us={p['zenoh1']:.1f} "
          f"py_zenoh2_us={p['zenoh2']:.1f} slow2_jacobi_us={slow['jacobi'][0]:.0f} "
          f"slow2_gs_us={slow['gauss-seidel'][0]:.0f} load={max(load):.1f}"
          + (f" spin_us={args.spin_us:g} zenoh1_spin_med_ratio={m['zenoh1_spin'] / m['zenoh1']:.2f} "
             f"zenoh2_spin_med_ratio={m['zenoh2_spin'] / m['zenoh2']:.2f}" if "zenoh1_spin" in c else ""))


if __name__ == "__main__":
    main()
