"""zenoh's runtime and link knobs, each applied to our steps AND to the bare references (issue 2).

A knob like ``ZENOH_RUNTIME`` takes effect once per process, when zenoh builds its tokio runtimes,
so each setting gets a worker process of its own (master side) whose servers inherit it: the
bare servers of cosim_overhead.py and `cosim serve` of the compiled lag FMU. All workers stay up
together and take turns, round after round (interleaved repeats), each round timing every case
step by step:

  rt        a bare get round trip to one bare server process (the issue's reference)
  ps        a bare publication answered by a publication (what our steps take)
  fan2      one publication to two bare server processes, a reply channel each (the floor of two)
  fan2_1p   the same to two sessions of ONE bare server process (what the third process costs)
  ps_work   a bare publication answered by a publication after WORK_US of the server's CPU (a
            step's work: the FMU and our decoding and packing): zenoh plus what the step itself costs
  fan2_work the bare fan-out to two server processes, each spending WORK_US before it replies
  zenoh1    our master, one FMU served by `cosim serve` in another process
  zenoh2    our master, two FMUs served in two processes, coupled both ways (one fan-out step)

A setting is a name, an environment (``ZENOH_RUNTIME``, ``COSIM_ZENOH_SPIN_US``; ``default``:
zenoh's own runtimes everywhere, ``ours``: what cosim does, ``cosim.transport.session.RUNTIME`` in
`cosim serve` and the bare servers, zenoh's own in the master), a nice level and a CPU
placement (``--cpu`` of the master, and of the servers: the bare ones and ours alike). Prints,
per setting and case, the median over rounds of each round's mean (us), the 10th percentile of
single steps, the ratios of the goal (over rt) and of ours over the floors (fan2, *_work); ends with
``BENCH``. Settings are given by name (``--settings``; ``--list`` shows them).

    .venv/bin/python benchmarks/zenoh_knobs.py [--rounds 15] [--steps 200] [--settings default,ours] [--list]

Findings, with the figures: docs/transport.md, "Overhead over zenoh: what the floor is".
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO / "tests"))

ONE_THREAD = "(app: (worker_threads: 1), rx: (handover: app), tx: (handover: app), acc: (handover: app), " \
             "net: (handover: app))"
RX_ONE = "(rx: (worker_threads: 1))"
RX_ON_APP = "(app: (worker_threads: 1), rx: (handover: app))"
NET_ON_RX = "(rx: (worker_threads: 1), net: (handover: rx), acc: (handover: rx), tx: (handover: rx))"
APP_TWO = "(app: (worker_threads: 2), rx: (handover: app), tx: (handover: app), acc: (handover: app), " \
          "net: (handover: app))"
TX_APART = "(rx: (worker_threads: 2), acc: (handover: rx), net: (handover: rx), app: (handover: rx))"
# every runtime but tx (the keep-alives) on rx's two workers: a long step in one leaves the link alive
DEFAULT_RUNTIME = "__unset__"  # zenoh's own runtimes: the variable removed from the environment

OURS = "__ours__"  # cosim's default: RUNTIME (= TX_APART) in `cosim serve`, zenoh's own in the master
SETTINGS: dict[str, dict] = {
    "ours": {"runtime": OURS},
    "tx_apart": {"runtime": TX_APART},
    "master_one_srv_tx_apart": {"runtime": ONE_THREAD, "server_runtime": TX_APART},
    "master_one": {"runtime": ONE_THREAD, "server_runtime": DEFAULT_RUNTIME},
    "master_one_srv_2w": {"runtime": ONE_THREAD, "server_runtime": APP_TWO},
    "master_one_srv_netrx": {"runtime": ONE_THREAD, "server_runtime": NET_ON_RX},
    "srv_one": {"runtime": DEFAULT_RUNTIME, "server_runtime": ONE_THREAD},
    "unixsock": {"runtime": DEFAULT_RUNTIME, "endpoints": "unixsock"},
    "one_thread_unixsock": {"runtime": ONE_THREAD, "endpoints": "unixsock"},
    "nice_servers": {"runtime": DEFAULT_RUNTIME, "server_nice": 5},
    "master_one_srv_2w_nice": {"runtime": ONE_THREAD, "server_runtime": APP_TWO, "server_nice": 5},
    "default": {"runtime": DEFAULT_RUNTIME},
    "one_thread": {"runtime": ONE_THREAD},
    "one_thread_2w": {"runtime": APP_TWO},
    "rx_one": {"runtime": RX_ONE},
    "rx_on_app": {"runtime": RX_ON_APP},
    "net_on_rx": {"runtime": NET_ON_RX},
    "spin30": {"runtime": DEFAULT_RUNTIME, "spin_us": 30},
    "spin100": {"runtime": DEFAULT_RUNTIME, "spin_us": 100},
    "one_thread_spin30": {"runtime": ONE_THREAD, "spin_us": 30},
    "pin_servers": {"runtime": DEFAULT_RUNTIME, "server_cpus": [0, 1]},
    "pin_all": {"runtime": DEFAULT_RUNTIME, "master_cpu": 0, "server_cpus": [1, 1]},
    "one_thread_pin": {"runtime": ONE_THREAD, "server_cpus": [0, 1]},
}
CASES = ("rt", "ps", "fan2", "fan2_1p", "ps_work", "fan2_work", "zenoh1", "zenoh2")
WORK_US = float(os.environ.get("ZENOH_KNOBS_WORK_US", "25"))
"""us of CPU: our server's step beyond its reply's put (the FMU's set/doStep/get and our decoding
and packing: 20-28 us, zenoh_step_trace.py's thread CPU; in-process, warm, 10-24 us). Set
ZENOH_KNOBS_WORK_US=6 for the floor with only fmpy's own set/doStep/get of the compiled FMU."""


def setting_env(setting: dict, side: str = "runtime") -> dict[str, str]:
    """The environment of a setting's master (``side="runtime"``) or servers (``"server_runtime"``)."""
    env = dict(os.environ)
    runtime = setting.get(side, setting.get("runtime", DEFAULT_RUNTIME))
    if runtime == OURS:
        env.pop("ZENOH_RUNTIME", None)
        env.pop("COSIM_ZENOH_RUNTIME", None)
    elif runtime == DEFAULT_RUNTIME:
        env.pop("ZENOH_RUNTIME", None)
        env["COSIM_ZENOH_RUNTIME"] = "zenoh"  # none of ours either: zenoh's runtimes as zenoh makes them
    else:
        env["ZENOH_RUNTIME"] = runtime
    env["COSIM_ZENOH_SPIN_US"] = str(setting.get("spin_us", 0))
    env.update(setting.get("env", {}))
    return env


# -- the worker: one setting, its servers, its loops ----------------------------------------


def session_server(endpoints: list[str], work_us: float = 0.0) -> None:
    """The bare fan-out's far side as a zenoh session per endpoint in ONE process (fan2_1p: two), each
    request answered after ``work_us`` of this thread's CPU time spent spinning (the *_work cases:
    bare zenoh plus as much CPU as our server's step costs beyond its reply's put)."""
    import signal

    import cosim_overhead as co
    import zenoh
    from cosim_overhead import fan_keys

    from cosim.transport import protocol
    from cosim.transport.session import open_session, use_runtime

    reply = protocol.pack([1, True, {"y": 0.123456789, "n_steps": 12345}])
    sessions, publishers = [], {}
    use_runtime()  # the runtimes of `cosim serve`
    for endpoint in endpoints:
        session = open_session(listen=[endpoint], low_latency=True)
        server = co.server_id(endpoint)

        def on_fan(sample: zenoh.Sample, session=session, server=server) -> None:
            client = str(sample.key_expr).split("/")[2]
            publisher = publishers.get((client, server))
            if publisher is None:
                reply_key = fan_keys(client, server)[1]
                publisher = publishers[(client, server)] = session.declare_publisher(reply_key)
            if work_us:
                end = time.thread_time_ns() + int(work_us * 1e3)
                while time.thread_time_ns() < end:
                    pass
            publisher.put(reply)

        session.declare_subscriber(fan_keys("*", server)[0], zenoh.handlers.Callback(on_fan, indirect=False))
        sessions.append(session)
    stopped: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stopped.append(1))
    print("bare: ready", flush=True)
    while not stopped:
        time.sleep(0.1)
    for session in sessions:
        session.close()


def worker(setting: dict, steps: int) -> None:
    """Start this setting's servers and loops, then time one round per ``run`` line on stdin."""
    import cosim_overhead as co
    from resources.lag_fmu import build_lag_fmu

    cpus = setting.get("server_cpus") or [None, None]
    co.ENDPOINT_KIND = setting.get("endpoints", "tcp")
    fmu = build_lag_fmu(co.CACHE)
    master_env = dict(os.environ)
    os.environ.clear()
    os.environ.update(setting_env(setting, "server_runtime"))  # what the servers inherit
    if setting.get("server_nice"):
        co.SERVER_PREFIX[:] = ["nice", "-n", str(setting["server_nice"])]
    with tempfile.TemporaryDirectory(prefix="zenoh_knobs_") as tmp, contextlib.ExitStack() as stack:
        folder = Path(tmp)
        bare_eps = [co.free_endpoint(), co.free_endpoint()]
        procs: list[subprocess.Popen] = []
        stack.callback(co.stop, procs)  # whatever started, also when a later start fails
        procs += [co.start_bare_server(ep, cpu) for ep, cpu in zip(bare_eps, cpus, strict=True)]
        one_eps = [co.free_endpoint(), co.free_endpoint()]
        work_eps = [co.free_endpoint(), co.free_endpoint()]
        for eps, work_us in ((one_eps, 0.0), *(([ep], WORK_US) for ep in work_eps)):
            cmd = [*co.SERVER_PREFIX, sys.executable, __file__, "--session-server", *eps,
                   "--work-us", str(work_us)]
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
            procs.append(co._wait_ready(proc, "bare: ready"))
        ours = {"zenoh1": {"a": co.free_endpoint()},
                "zenoh2": {"a": co.free_endpoint(), "b": co.free_endpoint()}}
        for endpoints in ours.values():
            procs += [co.serve(folder, fmu, name, ep, cpu)
                      for (name, ep), cpu in zip(endpoints.items(), cpus, strict=False)]
        os.environ.clear()
        os.environ.update(master_env)  # before the master's zenoh starts its runtimes
        if setting.get("master_cpu") is not None:  # after the servers started (they inherit it), before
            os.sched_setaffinity(0, {setting["master_cpu"]})  # the master's zenoh threads start
        loops = {}
        for case, eps, kind in (("rt", bare_eps[:1], "get"), ("ps", bare_eps[:1], "pubsub"),
                                ("fan2", bare_eps, "fanout"), ("fan2_1p", one_eps, "fanout"),
                                ("ps_work", work_eps[:1], "fanout"), ("fan2_work", work_eps, "fanout")):
            loops[case], close = co.bare_loop(eps, kind)
            stack.callback(close)
        for case, endpoints in ours.items():
            run, close = co.master_loop(co.scenario_file(folder, fmu, endpoints, len(endpoints), steps * 400),
                                        spin_us=float(setting.get("spin_us", 0)))
            stack.callback(close)
            loops[case] = run
        for run in loops.values():
            run(100)  # warm-up
        print("ready", flush=True)
        for line in sys.stdin:
            if line.strip() != "run":
                break
            out = {}
            for case in CASES:
                out[case] = [loops[case](1) * 1e6 for _ in range(steps)]
            print(json.dumps(out), flush=True)


# -- the orchestrator ------------------------------------------------------------------------


def start_worker(name: str, steps: int) -> subprocess.Popen:
    cmd = [sys.executable, __file__, "--worker", name, "--steps", str(steps)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env=setting_env(SETTINGS[name]))
    line = proc.stdout.readline()
    if line.strip() != "ready":
        proc.kill()
        raise RuntimeError(f"setting {name}: its worker did not get ready ({line!r})")
    return proc


def summary(rounds: list[dict[str, list[float]]]) -> dict[str, tuple[float, float]]:
    """Per case: the median over rounds of each round's mean, and the 10th percentile of single steps."""
    out = {}
    for case in CASES:
        means = [statistics.fmean(r[case]) for r in rounds]
        singles = [t for r in rounds for t in r[case]]
        out[case] = (statistics.median(means), statistics.quantiles(singles, n=10)[0])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--steps", type=int, default=200, help="single steps per case and round")
    parser.add_argument("--settings", default="default,ours,one_thread,tx_apart,spin30,pin_servers")
    parser.add_argument("--list", action="store_true", help="list the settings and exit")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--session-server", nargs="+", help=argparse.SUPPRESS)
    parser.add_argument("--work-us", type=float, default=0.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.list:
        for name, setting in SETTINGS.items():
            print(f"{name:<20}{setting}")
        return
    if args.session_server:
        session_server(args.session_server, args.work_us)
        return
    if args.worker:
        worker(SETTINGS[args.worker], args.steps)
        return
    from tqdm import tqdm

    names = [n.strip() for n in args.settings.split(",") if n.strip()]
    unknown = [n for n in names if n not in SETTINGS]
    if unknown:
        sys.exit(f"--settings: unknown {unknown}; known: {', '.join(SETTINGS)}")
    start = f"{time.strftime('%H:%M:%S')} load {os.getloadavg()[0]:.2f}"
    workers = {name: start_worker(name, args.steps) for name in tqdm(names, desc="starting", unit="setting")}
    rounds: dict[str, list] = {name: [] for name in names}
    try:
        for _ in tqdm(range(args.rounds), desc="rounds", unit="round"):
            for name, proc in workers.items():
                proc.stdin.write("run\n")
                proc.stdin.flush()
                rounds[name].append(json.loads(proc.stdout.readline()))
    finally:
        for proc in workers.values():
            with contextlib.suppress(BrokenPipeError):
                proc.stdin.close()
        for proc in workers.values():
            proc.wait(timeout=60)
    end = f"{time.strftime('%H:%M:%S')} load {os.getloadavg()[0]:.2f}"
    print(f"\nstart {start}; end {end}; {args.rounds} rounds x {args.steps} single steps per case, settings "
          "taking turns; median of round means / 10th percentile of single steps, us")
    ratios = ("z1/rt", "z2/rt", "fan2/rt", "z2/fan2", "z1/psw", "z2/f2w", "f2w/rt")
    print(f"{'setting':<20}" + "".join(f"{c:>16}" for c in CASES) + "".join(f"{r:>8}" for r in ratios))
    bench = []
    for name in names:
        s = summary(rounds[name])
        cells = "".join(f"{s[c][0]:>8.1f}/{s[c][1]:<7.1f}" for c in CASES)
        pairs = (("zenoh1", "rt"), ("zenoh2", "rt"), ("fan2", "rt"), ("zenoh2", "fan2"),
                 ("zenoh1", "ps_work"), ("zenoh2", "fan2_work"), ("fan2_work", "rt"))
        r = dict(zip(ratios, (s[a][0] / s[b][0] for a, b in pairs), strict=True))
        print(f"{name:<20}{cells}" + "".join(f"{r[k]:>8.2f}" for k in ratios))
        bench += [f"{name}_{c}_us={s[c][0]:.1f}" for c in CASES]
        bench += [f"{name}_{k.replace('/', '_over_')}={v:.2f}" for k, v in r.items()]
    print("BENCH " + " ".join(bench) + f" load={os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
