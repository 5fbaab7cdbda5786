"""Several participants served from ONE process (cosim.transport.server_group, `cosim serve a.yaml b.yaml`).

    master --one put on cosim/<run>/step/in--> one process: a (slot 0), b (slot 1) stepped in one callback
           <--ONE reply on a/step/out: [seq, ok_a, outputs_a, [[1, ok_b, outputs_b]]]--

The group runs in this process here (its own zenoh session and endpoint) and counts the
replies each participant's server sends; the killed-server and CLI tests use `cosim serve`.
"""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest
from transport.lag_participant import PyLag
from transport.served import LAG_PARTICIPANT, LAGS, CountingServer, loopback_endpoint, write_yaml

from cosim.errors import ParticipantError
from cosim.master import Cosimulation
from cosim.recorders import MemoryRecorder
from cosim.scenario import Scenario
from cosim.transport.fanout import StepFanout
from cosim.transport.server_group import ServerGroup
from cosim.transport.session import TransportError
from cosim.transport.zenoh_client import RemoteParticipant
from cosim.transport.zenoh_server import ParticipantServer


def _scenario(algorithm: str, connections: list[tuple[str, str]], names: tuple[str, ...] = ("a", "b"),
              order: list[str] | None = None, multiples: dict[str, int] | None = None) -> Scenario:
    return Scenario.model_validate({
        "name": "group", "stop_time": 0.4, "step_size": 0.01, "algorithm": algorithm, "order": order,
        "participants": [{"name": n, "kind": "python", "source": "x:y", "parameters": {"y0": 0.3},
                          "step_multiple": (multiples or {}).get(n, 1)} for n in names],
        "connections": [{"from": f"{s}.y", "to": f"{d}.u"} for s, d in connections],
        "events": [{"time": 0.1, "variable": f"{names[0]}.u", "action": "bias", "value": 1.0}],
    })


def _run(scenario: Scenario, participants: dict) -> np.ndarray:
    rec = MemoryRecorder()
    sim = Cosimulation(scenario, participants, [rec])
    assert sim.run().status == "ok"
    return np.column_stack([rec.time] + [rec[n] for n in sim.recorded_names])


def _grouped_vs_local(scenario: Scenario, grouped: tuple[str, ...]) -> dict[str, CountingServer]:
    """Run ``scenario`` with ``grouped`` served by ONE ServerGroup (one endpoint) and the rest
    local, then all local; assert identical records; return the servers (for their counts)."""
    endpoint = loopback_endpoint()
    servers = {n: CountingServer(lambda run, n=n: PyLag(n, **LAGS[n]), n, endpoint=endpoint) for n in grouped}
    with ServerGroup(list(servers.values()), endpoint):
        names = [p.name for p in scenario.participants]
        parts = {n: (RemoteParticipant.at(n, endpoint, run_id="group-1", timeout_s=20.0)
                     if n in servers else PyLag(n, **LAGS[n])) for n in names}
        got = _run(scenario, parts)
    want = _run(scenario, {p.name: PyLag(p.name, **LAGS[p.name]) for p in scenario.participants})
    assert np.array_equal(got, want)  # bit for bit, not merely close
    assert np.ptp(got[:, 1]) > 0.1  # the coupling moved something
    return servers


def test_a_jacobi_step_of_two_participants_of_one_process_takes_one_reply_and_equals_in_process():
    servers = _grouped_vs_local(_scenario("jacobi", [("a", "b"), ("b", "a")]), ("a", "b"))
    assert [(s.replies, s.own) for s in servers.values()] == [(40, 0), (0, 0)]  # b's ride on a's


def test_a_member_finished_before_the_one_its_reply_rides_on_waits_for_it():
    """Gauss-Seidel order b, a, c: a and b (reading only c) step together, and the master finishes
    b first, whose reply comes inside a's (a has the lower slot)."""
    scenario = _scenario("gauss-seidel", [("c", "a"), ("c", "b"), ("a", "c"), ("b", "c")],
                         names=("a", "b", "c"), order=["b", "a", "c"])
    servers = _grouped_vs_local(scenario, ("a", "b"))
    assert [(s.replies, s.own) for s in servers.values()] == [(40, 0), (0, 0)]


def test_multi_rate_steps_alone_on_their_own_keys_and_together_with_one_reply():
    """b steps every 2nd communication step: then both in one message and one reply, a alone between."""
    scenario = _scenario("jacobi", [("a", "b"), ("b", "a")], multiples={"b": 2})
    servers = _grouped_vs_local(scenario, ("a", "b"))
    assert (servers["a"].replies, servers["a"].own) == (40, 20)
    assert (servers["b"].replies, servers["b"].own) == (0, 0)


def test_a_silent_group_times_out_naming_the_participants_it_serves():
    """b's step at t >= 0.05 s hangs 1.5 s, so the one reply (a's and b's) is late past timeout_s."""
    endpoint = loopback_endpoint()
    slow = {"a": {}, "b": {"sleep_at_s": 0.05, "sleep_s": 1.5}}
    servers = [ParticipantServer(lambda run, n=n: PyLag(n, **slow[n]), n, endpoint=endpoint) for n in "ab"]
    with ServerGroup(servers, endpoint):
        remotes = {n: RemoteParticipant.at(n, endpoint, run_id="group-2", timeout_s=0.4) for n in "ab"}
        sim = Cosimulation(_scenario("jacobi", [("a", "b"), ("b", "a")]), remotes)
        with pytest.raises(ParticipantError, match=r"participant 'a': step failed at t=0\.05 s: no "
                           r"reply from the server at tcp/127\.0\.0\.1:\d+ \(serving a, b\) within "
                           r"timeout_s=0\.4 s"):
            sim.run()
        assert (sim.summary.status, sim.summary.steps) == ("failed", 5)


class BigOutputs(PyLag):
    """A lag whose outputs carry 40 kB of padding: two of them do not fit one reply message."""

    def get_outputs(self):
        return {**super().get_outputs(), "pad": self.name * 40_000}


def test_replies_too_big_for_one_message_go_one_per_participant():
    endpoint = loopback_endpoint()
    servers = [CountingServer(lambda run, n=n: BigOutputs(n), n, endpoint=endpoint) for n in "ab"]
    with ServerGroup(servers, endpoint):
        a, b = (RemoteParticipant.at(n, endpoint, run_id="group-3", timeout_s=20.0) for n in "ab")
        group = StepFanout([a, b])
        try:
            for p in (a, b):
                p.setup(0.0, {})
                p.set_inputs({"u": 1.0})
            group.start(0.0, [(a, 0.1), (b, 0.1)])
            b.finish_step()  # b first: it takes a's reply first, then its own
            a.finish_step()
            outputs = {p.name: p.get_outputs() for p in (a, b)}
        finally:
            for p in (a, b):
                p.terminate()
    assert [(s.replies, s.own) for s in servers] == [(1, 0), (1, 0)]  # one reply each, not one for both
    assert outputs["a"]["pad"] == "a" * 40_000 and outputs["b"]["pad"] == "b" * 40_000
    assert outputs["a"]["n_steps"] == outputs["b"]["n_steps"] == 1


def test_a_group_refuses_a_participant_name_given_twice():
    endpoint = loopback_endpoint()
    with pytest.raises(TransportError, match="participant 'a' is given twice"):
        ServerGroup([ParticipantServer(lambda run: PyLag("a"), "a", endpoint=endpoint) for _ in range(2)],
                    endpoint)


def test_cosim_serve_of_two_files_killed_mid_run_names_both_and_keeps_the_steps_before(tmp_path, serve):
    """`cosim serve a.yaml b.yaml`; b kills the process at t = 0.5 s: the error names the server's
    participants, and the time series up to then is on disk."""
    endpoint = loopback_endpoint()
    for n, options in (("a", {}), ("b", {"die_at_s": 0.5})):
        write_yaml(tmp_path / f"{n}.yaml", {"name": n, "kind": "python",
                                            "source": f"{LAG_PARTICIPANT}:make_lag",
                                            "options": {"name": n, **options}})
    scenario = write_yaml(tmp_path / "killed.yaml", {
        "name": "killed", "start_time": 0.0, "stop_time": 1.0, "step_size": 0.01, "algorithm": "jacobi",
        "participants": [{"name": n, "kind": "python", "source": f"{LAG_PARTICIPANT}:make_lag",
                          "parameters": {"y0": 1.0},
                          "transport": {"kind": "zenoh", "endpoint": endpoint, "timeout_s": 30.0}}
                         for n in "ab"],
        "connections": [{"from": "a.y", "to": "b.u"}, {"from": "b.y", "to": "a.u"}],
        "recording": {"variables": ["a.y", "b.n_steps"], "every": 1, "format": "csv"},
    })
    served = serve(tmp_path / "a.yaml", endpoint, str(tmp_path / "b.yaml"))
    assert any("participant=a,b" in line for line in served.lines)
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scenario), "--quiet",
                           "--results", str(tmp_path / "results")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert f"no reply from the server at {endpoint} (serving a, b): it stopped or died" in proc.stderr
    assert served.proc.wait(timeout=10) < 0  # killed by its own SIGKILL
    (run_dir,) = (tmp_path / "results" / "killed").iterdir()
    with (run_dir / "timeseries.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert float(rows[-1]["time"]) == pytest.approx(0.5) and int(rows[-1]["b.n_steps"]) == 50


def test_cosim_serve_refuses_two_files_of_one_name_naming_the_second(tmp_path):
    first = write_yaml(tmp_path / "one.yaml", {"name": "lag", "kind": "python",
                                               "source": f"{LAG_PARTICIPANT}:make_lag"})
    second = write_yaml(tmp_path / "two.yaml", {"name": "lag", "kind": "python",
                                                "source": f"{LAG_PARTICIPANT}:make_lag"})
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "serve", str(first), str(second), "--endpoint",
                           loopback_endpoint()], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "two.yaml" in proc.stderr and f"participant 'lag' is served by {first} already" in proc.stderr


def test_cosim_serve_of_two_files_once_exits_when_the_run_has_terminated_both(tmp_path, serve):
    endpoint = loopback_endpoint()
    paths = [write_yaml(tmp_path / f"{n}.yaml", {"name": n, "kind": "python", "options": {"name": n},
                                                 "source": f"{LAG_PARTICIPANT}:make_lag"}) for n in "ab"]
    served = serve(paths[0], endpoint, str(paths[1]), "--once")
    a, b = (RemoteParticipant.at(n, endpoint, timeout_s=10.0) for n in "ab")
    for p in (a, b):
        p.setup(0.0, {})
        p.step(0.0, 0.1)
    a.terminate()
    with pytest.raises(subprocess.TimeoutExpired):  # b is still set up: the server serves on
        served.proc.wait(timeout=1.0)
    b.terminate()
    assert served.proc.wait(timeout=20) == 0  # exited by itself, no signal
    served.stop()
    log = "\n".join(served.lines)
    assert all(f"participant '{n}' terminated after 1 steps" in log for n in "ab")
