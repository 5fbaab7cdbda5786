"""Two remote participants of one master stepped by ONE publication (cosim.transport.fanout).

    master --one put on cosim/<run>/step/in--> server a (takes slot 0) --reply on a/step/out--> master
                                           \\-> server b (takes slot 1) --reply on b/step/out--> master

The servers here run in this process (each its own zenoh session and endpoint) and count
the step messages they take on each key; the killed-server test serves both with `cosim serve`.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from transport.lag_participant import PyLag
from transport.served import LAG_PARTICIPANT, LAGS, CountingServer, loopback_endpoint, write_yaml

from cosim.errors import ParticipantError
from cosim.master import Cosimulation
from cosim.recorders import MemoryRecorder
from cosim.scenario import Scenario
from cosim.transport.fanout import StepFanout
from cosim.transport.zenoh_client import RemoteParticipant
from cosim.transport.zenoh_server import ParticipantServer


def _scenario(algorithm: str, connections: list[tuple[str, str]], multiples: dict[str, int] | None = None,
              names: tuple[str, ...] = ("a", "b"), steps: int = 40) -> Scenario:
    return Scenario.model_validate({
        "name": "fan", "stop_time": 0.01 * steps, "step_size": 0.01, "algorithm": algorithm,
        "participants": [{"name": n, "kind": "python", "source": "x:y", "parameters": {"y0": 0.3},
                          "step_multiple": (multiples or {}).get(n, 1)} for n in names],
        "connections": [{"from": f"{s}.y", "to": f"{d}.u"} for s, d in connections],
        "events": [{"time": 0.1, "variable": f"{names[0]}.u", "action": "bias", "value": 1.0}],
    })


def _run(scenario: Scenario, participants: dict) -> tuple[list[str], np.ndarray]:
    rec = MemoryRecorder()
    sim = Cosimulation(scenario, participants, [rec])
    assert sim.run().status == "ok"
    return sim.recorded_names, np.column_stack([rec.time] + [rec[n] for n in sim.recorded_names])


def _remote_vs_local(scenario: Scenario, remote: tuple[str, ...]) -> tuple[dict[str, CountingServer], bool]:
    """Run ``scenario`` with the participants ``remote`` served here over zenoh and the rest
    local, then all local; assert identical records; return the servers (for their counts)."""
    servers = {n: CountingServer(lambda run, n=n: PyLag(n, **LAGS[n]), n, endpoint=loopback_endpoint())
               for n in remote}
    for server in servers.values():
        server.start()
    try:
        names = [p.name for p in scenario.participants]
        parts = {n: (RemoteParticipant.at(n, servers[n].endpoint, run_id="fan-1", timeout_s=20.0)
                     if n in servers else PyLag(n, **LAGS[n])) for n in names}
        names_r, got = _run(scenario, parts)
    finally:
        for server in servers.values():
            server.close()
    names_l, want = _run(scenario, {p.name: PyLag(p.name, **LAGS[p.name]) for p in scenario.participants})
    assert names_r == names_l
    assert np.array_equal(got, want)  # bit for bit, not merely close
    assert np.ptp(got[:, 1]) > 0.1  # the coupling moved something
    return servers


def test_jacobi_steps_two_remotes_with_one_publication_and_equals_in_process():
    servers = _remote_vs_local(_scenario("jacobi", [("a", "b"), ("b", "a")]), ("a", "b"))
    assert [(s.fanned, s.own) for s in servers.values()] == [(40, 0), (40, 0)]


def test_multi_rate_fans_out_only_when_both_are_due():
    """b steps every 2nd communication step: then both go in one message, in between a alone."""
    scenario = _scenario("jacobi", [("a", "b"), ("b", "a")], multiples={"b": 2}, steps=41)
    servers = _remote_vs_local(scenario, ("a", "b"))
    # 21 steps of b (the last one cut at stop_time), each with a's in one message; a alone 20 times
    assert (servers["a"].fanned, servers["a"].own) == (21, 20)
    assert (servers["b"].fanned, servers["b"].own) == (21, 0)


def test_gauss_seidel_fans_out_a_group_without_mutual_dependency():
    """order a, b, c: a and b read only c, so they step together; c reads both, after them."""
    scenario = _scenario("gauss-seidel", [("c", "a"), ("c", "b"), ("a", "c"), ("b", "c")],
                         names=("a", "b", "c"))
    servers = _remote_vs_local(scenario, ("a", "b"))
    assert [(s.fanned, s.own) for s in servers.values()] == [(40, 0), (40, 0)]


def test_gauss_seidel_steps_dependent_remotes_one_after_the_other():
    """b reads a's output of the same step: no fan-out, b's request leaves after a's reply."""
    servers = _remote_vs_local(_scenario("gauss-seidel", [("a", "b"), ("b", "a")]), ("a", "b"))
    assert [(s.fanned, s.own) for s in servers.values()] == [(0, 40), (0, 40)]


def test_reset_reopens_the_shared_session_and_repeats_the_episode():
    """terminate closes the group's session with its last member; the next setup opens it again."""
    servers = [CountingServer(lambda run, n=n: PyLag(n, **LAGS[n]), n, endpoint=loopback_endpoint()).start()
               for n in "ab"]
    try:
        scenario = _scenario("jacobi", [("a", "b"), ("b", "a")])
        sim = Cosimulation(scenario, {s.name: RemoteParticipant.at(s.name, s.endpoint, run_id="fan-3",
                                                                   timeout_s=20.0) for s in servers})
        episodes = []
        for _ in range(3):
            sim.reset()
            episodes.append(sim.advance(0.2))
        sim.close()
    finally:
        for s in servers:
            s.close()
    assert episodes[0] == episodes[1] == episodes[2]
    assert episodes[0]["a.n_steps"] == 20
    assert [(s.fanned, s.own) for s in servers] == [(60, 0), (60, 0)]


def test_a_silent_one_of_two_times_out_naming_it():
    """b's step at t >= 0.05 s hangs 1.5 s; its timeout is 0.4 s: the error names b, not a."""
    servers = [CountingServer(lambda run: PyLag("a"), "a", endpoint=loopback_endpoint()).start(),
               CountingServer(lambda run: PyLag("b", sleep_at_s=0.05, sleep_s=1.5), "b",
                              endpoint=loopback_endpoint()).start()]
    try:
        sim = Cosimulation(_scenario("jacobi", [("a", "b"), ("b", "a")]),
                           {s.name: RemoteParticipant.at(s.name, s.endpoint, run_id="fan-4", timeout_s=0.4)
                            for s in servers})
        with pytest.raises(ParticipantError, match=r"participant 'b': step failed at t=0\.05 s: no reply "
                           r"from the server at tcp/127\.0\.0\.1:\d+ within timeout_s=0\.4 s"):
            sim.run()
        assert (sim.summary.status, sim.summary.steps) == ("failed", 5)
    finally:
        for s in servers:
            s.close()


def test_a_fanout_too_big_for_one_message_goes_as_two_and_one_too_big_is_named():
    servers = [CountingServer(lambda run, n=n: PyLag(n), n, endpoint=loopback_endpoint()).start()
               for n in "ab"]
    a, b = (RemoteParticipant.at(s.name, s.endpoint, run_id="fan-2", timeout_s=20.0) for s in servers)
    try:
        group = StepFanout([a, b])
        for p in (a, b):
            p.setup(0.0, {})
            p.set_inputs({"u": 1.0, "pad": "x" * 40_000})  # 80 kB together, 40 kB each
        group.start(0.0, [(a, 0.1), (b, 0.1)])
        a.finish_step()
        b.finish_step()
        assert a.get_outputs()["n_steps"] == b.get_outputs()["n_steps"] == 1
        assert [(s.fanned, s.own) for s in servers] == [(0, 1), (0, 1)]
        a.set_inputs({"u": 1.0})
        b.set_inputs({"pad": "x" * 70_000})
        with pytest.raises(ParticipantError,
                           match=r"participant 'b'.*inputs take 700\d\d bytes, more than the 65000"):
            group.start(0.1, [(a, 0.1), (b, 0.1)])
    finally:
        for p in (a, b):
            p.terminate()
        for s in servers:
            s.close()


def test_one_of_two_served_remotes_killed_mid_run_is_named_and_the_steps_before_are_kept(tmp_path, serve):
    """Both served by `cosim serve`; b kills itself at t = 0.5 s: the error names b, at once."""
    endpoints = {n: loopback_endpoint() for n in "ab"}
    options = {"a": {}, "b": {"die_at_s": 0.5}}
    for n in "ab":
        write_yaml(tmp_path / f"{n}.yaml", {"name": n, "kind": "python",
                                            "source": f"{LAG_PARTICIPANT}:make_lag",
                                            "options": {"name": n, **options[n]}})
    scenario = write_yaml(tmp_path / "killed2.yaml", {
        "name": "killed2", "start_time": 0.0, "stop_time": 1.0, "step_size": 0.01, "algorithm": "jacobi",
        "participants": [{"name": n, "kind": "python", "source": f"{LAG_PARTICIPANT}:make_lag",
                          "parameters": {"y0": 1.0},
                          "transport": {"kind": "zenoh", "endpoint": endpoints[n], "timeout_s": 30.0}}
                         for n in "ab"],
        "connections": [{"from": "a.y", "to": "b.u"}, {"from": "b.y", "to": "a.u"}],
        "recording": {"variables": ["a.y", "b.y", "b.n_steps"], "every": 1, "format": "csv"},
    })
    served = {n: serve(tmp_path / f"{n}.yaml", endpoints[n]) for n in "ab"}
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scenario), "--quiet",
                           "--results", str(tmp_path / "results")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert "participant 'b'" in proc.stderr and "stopped or died" in proc.stderr
    assert "participant 'a'" not in proc.stderr
    assert served["b"].proc.wait(timeout=10) < 0  # killed by its own SIGKILL
    assert served["a"].proc.poll() is None  # a is still up, terminated by the master: serves on
    (run_dir,) = (tmp_path / "results" / "killed2").iterdir()
    assert json.loads((run_dir / "run.json").read_text())["status"] == "failed"
    with (run_dir / "timeseries.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert float(rows[-1]["time"]) == pytest.approx(0.5) and len(rows) == 51
    assert int(rows[-1]["b.n_steps"]) == 50
    # the kept steps are those of an all-local run, bit for bit
    rec = MemoryRecorder()
    local = Cosimulation(Scenario.model_validate(_as_local(scenario)), {n: PyLag(n) for n in "ab"}, [rec])
    local.reset()
    local.advance(0.5)
    local.close()
    assert [float(r["a.y"]) for r in rows] == list(rec["a.y"])
    assert [float(r["b.y"]) for r in rows] == list(rec["b.y"])


def _as_local(path: Path) -> dict:
    import yaml

    data = yaml.safe_load(path.read_text())
    for p in data["participants"]:
        p.pop("transport")
    return data


def test_the_step_query_of_sessions_1_to_3_is_gone_and_named_so():
    """Steps are publications only; a `step` query (an old master) gets an error naming the ops."""
    import time

    from cosim.transport import protocol
    from cosim.transport.session import open_session

    server = ParticipantServer(lambda run: PyLag("a"), "a", endpoint=loopback_endpoint()).start()
    session = open_session(connect=[server.endpoint], low_latency=True)
    try:
        querier = session.declare_querier("cosim/r/a/step", timeout=10.0)
        while not querier.matching_status.matching:
            time.sleep(0.005)
        reply = querier.get(payload=protocol.pack([0.0, 0.1, {}])).recv()
        assert reply.ok is None
        err = protocol.error_from_payload(reply.err.payload.to_bytes())
        assert err["call"] == "step"
        assert "unknown op (known: describe, setup, set, save_state" in err["detail"]
    finally:
        session.close()
        server.close()


def test_a_reply_polled_before_blocking_changes_nothing_and_a_bad_setting_is_named(monkeypatch):
    from cosim.transport.session import TransportError
    from cosim.transport.zenoh_client import SPIN_ENV

    monkeypatch.setenv(SPIN_ENV, "40")
    assert RemoteParticipant.at("a", "tcp/127.0.0.1:1").spin_s == pytest.approx(40e-6)
    servers = _remote_vs_local(_scenario("jacobi", [("a", "b"), ("b", "a")]), ("a", "b"))
    assert [(s.fanned, s.own) for s in servers.values()] == [(40, 0), (40, 0)]
    for bad in ("fast", "-5", "1e6"):
        monkeypatch.setenv(SPIN_ENV, bad)
        with pytest.raises(TransportError, match=rf"{SPIN_ENV}='{bad}': give the microseconds to poll"):
            RemoteParticipant.at("a", "tcp/127.0.0.1:1")
