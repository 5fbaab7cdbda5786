"""`cosim serve` in another process, reached by RemoteParticipant over zenoh on loopback.

    test process                         `cosim serve lag.yaml` (subprocess)
    RemoteParticipant --tcp/127.0.0.1--> ParticipantServer -- FmuParticipant(lag.fmu)
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from transport.served import lag_fmu_yaml, lag_python_yaml, serve_command, write_yaml

from cosim.errors import ParticipantError
from cosim.participants.fmu import FmuParticipant
from cosim.transport.zenoh_client import RemoteParticipant


@pytest.fixture
def endpoint(free_tcp_port: int) -> str:
    return f"tcp/127.0.0.1:{free_tcp_port}"


def _step_response(p, n: int, dt: float, u: float) -> np.ndarray:
    p.setup(0.0, {"K": 2.0, "T": 0.25})
    ys = [p.get_outputs()["y"]]
    for k in range(n):
        p.set_inputs({"u": u})
        p.start_step(k * dt, dt)
        p.finish_step()
        ys.append(p.get_outputs()["y"])
    return np.array(ys)


def test_served_fmu_equals_in_process_fmu_and_the_analytic_response(tmp_path, lag_fmu, serve, endpoint):
    served = serve(lag_fmu_yaml(tmp_path, lag_fmu, T=1.0), endpoint)  # the master's T overrides this
    assert "participant=lag" in served.lines[-1] and endpoint in served.lines[-1]
    remote = RemoteParticipant.at("lag", endpoint, run_id="same", timeout_s=10.0)
    try:
        got = _step_response(remote, 100, 0.01, 1.0)
        assert remote.get_outputs()["n_steps"] == 100
        assert remote.can_save_state  # the FMU's fmi2Get/SetFMUstate, over the wire
        saved = remote.save_state()
        remote.step(1.0, 0.5)
        assert remote.get_outputs()["n_steps"] == 101
        remote.load_state(saved)
        assert remote.get_outputs() == {"y": got[-1], "n_steps": 100}
    finally:
        remote.terminate()
    local = FmuParticipant("lag", lag_fmu)
    try:
        want = _step_response(local, 100, 0.01, 1.0)
    finally:
        local.terminate()
    assert np.array_equal(got, want)  # bit for bit
    t = np.arange(101) * 0.01
    assert np.max(np.abs(got - 2.0 * (1.0 - np.exp(-t / 0.25)))) < 1e-12
    assert served.stop() == 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_serve_stops_cleanly_on_a_signal(tmp_path, serve, endpoint, sig):
    served = serve(lag_python_yaml(tmp_path), endpoint)
    remote = RemoteParticipant.at("lag", endpoint, timeout_s=10.0)
    remote.setup(0.0, {})  # left set up: the server must terminate it on the way out
    remote.step(0.0, 0.1)
    assert served.stop(sig) == 0
    assert served.lines[-1] == "cosim serve: stopped participant=lag"
    remote.close()


def test_serve_once_exits_after_the_run_terminates(tmp_path, serve, endpoint):
    served = serve(lag_python_yaml(tmp_path), endpoint, "--once")
    remote = RemoteParticipant.at("lag", endpoint, timeout_s=10.0)
    remote.setup(0.0, {})
    remote.step(0.0, 0.1)
    remote.terminate()
    assert served.proc.wait(timeout=20) == 0  # exited by itself, no signal
    served.stop()  # collects the rest of its output
    log = "\n".join(served.lines)
    assert "run default: participant 'lag' set up at t=0 s" in log
    assert "terminated after 1 steps, at t=0.1 s" in log


def test_server_killed_mid_run_is_named_at_once(tmp_path, serve, endpoint):
    """The server dies (SIGKILL) in its 4th step: zenoh closes the query without a reply,
    long before the 30 s timeout, and the error names participant, call and time."""
    served = serve(lag_python_yaml(tmp_path, die_at_s=0.3), endpoint)
    remote = RemoteParticipant.at("lag", endpoint, run_id="kill", timeout_s=30.0)
    remote.setup(0.0, {})
    for k in range(3):
        remote.step(k * 0.1, 0.1)
    with pytest.raises(ParticipantError) as info:
        remote.step(0.3, 0.1)
    err = info.value
    assert (err.participant, err.call) == ("lag", "step")
    assert err.time == pytest.approx(0.3)
    assert "stopped or died" in err.detail and endpoint in err.detail
    assert served.proc.wait(timeout=10) == -signal.SIGKILL
    remote.terminate()  # the server is gone: terminate must not raise


def test_a_silent_server_times_out_with_the_participant_named(tmp_path, serve, endpoint):
    served = serve(lag_python_yaml(tmp_path), endpoint)
    remote = RemoteParticipant.at("lag", endpoint, run_id="stop", timeout_s=1.5)
    remote.setup(0.0, {})
    served.proc.send_signal(signal.SIGSTOP)
    _wait_stopped(served.proc.pid)
    try:
        with pytest.raises(ParticipantError) as info:
            remote.step(0.0, 0.1)
    finally:
        served.proc.send_signal(signal.SIGCONT)
    assert info.value.participant == "lag"
    assert "within timeout_s=1.5 s" in info.value.detail
    started = time.monotonic()
    remote.terminate()  # does not wait another timeout_s for the silent server
    assert time.monotonic() - started < 1.2  # a terminate query would wait 1.5 s on the silent server


def test_a_late_reply_to_a_timed_out_step_is_not_taken_for_the_next(tmp_path, serve, endpoint):
    """The server is stopped through a step's timeout, then resumes: it answers the old step
    late, and the next step must return its OWN reply (the server has stepped twice by then)."""
    served = serve(lag_python_yaml(tmp_path), endpoint)
    remote = RemoteParticipant.at("lag", endpoint, run_id="late", timeout_s=1.0)
    remote.setup(0.0, {})
    served.proc.send_signal(signal.SIGSTOP)
    _wait_stopped(served.proc.pid)  # kill() returns before the stop lands: a fast server could answer
    try:
        with pytest.raises(ParticipantError, match="within timeout_s=1 s"):
            remote.step(0.0, 0.1)
    finally:
        served.proc.send_signal(signal.SIGCONT)
    remote.step(0.1, 0.1)
    assert remote.get_outputs()["n_steps"] == 2  # the stale reply (n_steps 1) was dropped
    remote.step(0.2, 0.1)
    assert remote.get_outputs()["n_steps"] == 3
    remote.terminate()


def _wait_stopped(pid: int, timeout_s: float = 10.0) -> None:
    """Until every thread of ``pid`` is stopped (state T in /proc/PID/task/*/stat)."""
    from pathlib import Path

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        states = [(task / "stat").read_text().rsplit(")", 1)[1].split()[0]
                  for task in Path(f"/proc/{pid}/task").iterdir()]
        if all(state == "T" for state in states):
            return
        time.sleep(0.001)
    raise AssertionError(f"process {pid} did not stop within {timeout_s} s")


def _serve_fails(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True,
                          timeout=60)


def test_serve_a_missing_file_names_it(tmp_path, endpoint):
    missing = tmp_path / "nope.yaml"
    proc = _serve_fails(*serve_command(missing, endpoint)[3:])
    assert proc.returncode == 1
    assert str(missing) in proc.stderr and "file not found" in proc.stderr


def test_serve_a_bad_participant_file_names_the_field(tmp_path, endpoint):
    bad = write_yaml(tmp_path / "bad.yaml", {"name": "lag", "kind": "fmu", "source": "missing.fmu"})
    proc = _serve_fails(*serve_command(bad, endpoint)[3:])
    assert proc.returncode == 1
    assert "bad.yaml" in proc.stderr and "source" in proc.stderr and "missing.fmu" in proc.stderr


def test_serve_a_bad_endpoint_says_how_to_write_one(tmp_path):
    proc = _serve_fails(*serve_command(lag_python_yaml(tmp_path), "127.0.0.1:7447")[3:])
    assert proc.returncode == 1
    assert "'127.0.0.1:7447' is not a zenoh locator" in proc.stderr and "tcp/HOST:PORT" in proc.stderr


def test_serve_runs_on_the_cpu_it_is_given_and_refuses_one_it_may_not_use(tmp_path, serve, endpoint):
    import os
    from pathlib import Path

    cpu = max(os.sched_getaffinity(0))
    served = serve(lag_python_yaml(tmp_path), endpoint, "--cpu", str(cpu))
    remote = RemoteParticipant.at("lag", endpoint, run_id="pin", timeout_s=20.0)
    try:
        remote.setup(0.0, {})
        remote.step(0.0, 0.1)
        assert remote.get_outputs()["n_steps"] == 1
        tasks = Path(f"/proc/{served.proc.pid}/task")
        allowed = {line.split(":")[1].strip() for tid in tasks.iterdir()
                   for line in (tid / "status").read_text().splitlines()
                   if line.startswith("Cpus_allowed_list")}
        assert allowed == {str(cpu)}  # zenoh's threads too: they started after the pin
    finally:
        remote.terminate()
    bad = _serve_fails(*serve_command(lag_python_yaml(tmp_path, "other"), endpoint)[3:], "--cpu", "999")
    assert bad.returncode == 2
    assert "--cpu" in bad.stderr and "'999' is not a list of CPUs this process may use" in bad.stderr


def test_serve_runs_zenoh_on_our_runtimes_unless_told_otherwise(tmp_path, serve, endpoint, monkeypatch):
    """`cosim serve` hands zenoh's runtimes but tx to rx's two workers (cosim.transport.session.RUNTIME):
    a linked server has threads rx-0, rx-1 and tx-0 and none of app, acc or net; with
    COSIM_ZENOH_RUNTIME=zenoh it has zenoh's own (acc and net among them)."""
    from pathlib import Path

    from transport.served import loopback_endpoint

    def threads(served) -> set[str]:
        remote = RemoteParticipant.at("lag", served.endpoint, run_id="rt", timeout_s=20.0)
        try:
            remote.setup(0.0, {})
            remote.step(0.0, 0.1)
            assert remote.get_outputs()["n_steps"] == 1
            tasks = Path(f"/proc/{served.proc.pid}/task")
            return {(tid / "comm").read_text().strip() for tid in tasks.iterdir()}
        finally:
            remote.terminate()

    monkeypatch.delenv("ZENOH_RUNTIME", raising=False)
    ours = threads(serve(lag_python_yaml(tmp_path), endpoint))
    assert {"rx-0", "rx-1", "tx-0"} <= ours
    assert not any(t.split("-")[0] in ("app", "acc", "net") for t in ours)
    monkeypatch.setenv("COSIM_ZENOH_RUNTIME", "zenoh")
    theirs = threads(serve(lag_python_yaml(tmp_path, "lag"), loopback_endpoint()))
    assert {"acc-0", "net-0"} <= theirs


def test_serve_with_a_zenoh_runtime_zenoh_cannot_read_names_the_variable(tmp_path, endpoint, monkeypatch):
    monkeypatch.setenv("ZENOH_RUNTIME", "(rx: (worker_threads: 1), bogus: ())")  # read by the child's zenoh
    proc = _serve_fails(*serve_command(lag_python_yaml(tmp_path), endpoint)[3:])
    assert proc.returncode == 1
    assert "ZENOH_RUNTIME='(rx: (worker_threads: 1), bogus: ())'" in proc.stderr
    assert "bogus" in proc.stderr and endpoint in proc.stderr and "Traceback" not in proc.stderr


def test_serve_on_a_port_in_use_says_so(tmp_path, serve, endpoint):
    serve(lag_python_yaml(tmp_path), endpoint)
    proc = _serve_fails(*serve_command(lag_python_yaml(tmp_path, "other"), endpoint)[3:])
    assert proc.returncode == 1
    assert endpoint in proc.stderr and "in use" in proc.stderr



def test_a_killed_master_makes_a_once_server_clean_up_and_exit(tmp_path, serve, endpoint):
    served = serve(lag_python_yaml(tmp_path), endpoint, "--once")
    master = subprocess.Popen([sys.executable, "-c", (
        "import sys, time\n"
        "from cosim.transport.zenoh_client import RemoteParticipant\n"
        f"p = RemoteParticipant.at('lag', '{endpoint}', run_id='doomed', timeout_s=10.0)\n"
        "p.setup(0.0, {})\n"
        "p.step(0.0, 0.1)\n"
        "print('stepped', flush=True)\n"
        "time.sleep(60)\n")], stdout=subprocess.PIPE, text=True)
    try:
        assert master.stdout.readline().strip() == "stepped"
    finally:
        master.kill()
        master.wait(timeout=10)
    assert served.proc.wait(timeout=20) == 0
    served.stop()
    assert "run doomed: its master is gone without terminating participant 'lag'" in "\n".join(served.lines)


@pytest.mark.slow
def test_a_step_longer_than_the_zenoh_lease_keeps_the_link(tmp_path, serve, endpoint):
    """Steps run in zenoh's network thread on the server: one of 12 s (zenoh's lease is 10 s)
    must still be answered, and the link must still carry the terminate after it."""
    serve(lag_python_yaml(tmp_path, sleep_at_s=0.1, sleep_s=12.0), endpoint)
    remote = RemoteParticipant.at("lag", endpoint, run_id="long", timeout_s=60.0)
    remote.setup(0.0, {})
    remote.step(0.0, 0.1)
    started = time.monotonic()
    remote.step(0.1, 0.1)
    assert time.monotonic() - started >= 12.0
    assert remote.get_outputs()["n_steps"] == 2
    remote.terminate()  # a query: raises if the link is gone
