"""RemoteParticipant against a ParticipantServer in this process (its own zenoh session).

    test -- RemoteParticipant --zenoh tcp/127.0.0.1:PORT--> ParticipantServer -- PyLag

The remote results must equal the local ones exactly: the transport carries float64
values bit for bit and calls the participant in the same order.
"""

from __future__ import annotations

import math
import pickle
import time

import pytest
import zenoh
from transport.lag_participant import PyLag

from cosim.errors import ParticipantError
from cosim.participant import Variable
from cosim.transport.zenoh_client import OutputsWatcher, RemoteParticipant
from cosim.transport.zenoh_server import ParticipantServer


@pytest.fixture
def endpoint(free_tcp_port: int) -> str:
    return f"tcp/127.0.0.1:{free_tcp_port}"


@pytest.fixture
def served_lag(endpoint: str):
    """A PyLag served in this process; yields (server, the list of participants it built)."""
    built: list[PyLag] = []

    def factory(run_id: str) -> PyLag:
        built.append(PyLag("lag", K=2.0, T=0.25, fail_at_s=0.5))
        return built[-1]

    with ParticipantServer(factory, "lag", endpoint=endpoint) as server:
        yield server, built


def _drive(p, n: int, dt: float, u_of_t) -> list[tuple[float, int]]:
    p.setup(0.0, {"y0": 0.5})
    out = [(p.get_outputs()["y"], p.get_outputs()["n_steps"])]
    for k in range(n):
        t = k * dt
        p.set_inputs({"u": u_of_t(t)})
        p.start_step(t, dt)
        p.finish_step()
        o = p.get_outputs()
        out.append((o["y"], o["n_steps"]))
    return out


def test_remote_equals_local_bit_for_bit(served_lag, endpoint):
    remote = RemoteParticipant.at("lag", endpoint, run_id="r1", timeout_s=30.0)
    try:
        names = {v.name: v.causality for v in remote.variables()}
        assert names == {"u": "input", "y": "output", "n_steps": "output", "K": "parameter", "T": "parameter",
                         "y0": "parameter"}
        assert remote.can_save_state
        u = lambda t: math.sin(7.0 * t) + 0.3  # noqa: E731
        got = _drive(remote, 40, 0.01, u)
    finally:
        remote.terminate()
    want = _drive(PyLag("lag", K=2.0, T=0.25), 40, 0.01, u)
    assert got == want  # exact: float64 over msgpack is lossless
    assert got[-1][1] == 40
    assert served_lag[1][0].terminated


def test_two_remotes_overlap_their_round_trips(endpoint):
    """start_step on both, then finish_step on both: the second server is already stepping
    while the first is still busy (each step sleeps 200 ms on its server: ample on a loaded machine)."""
    spans: dict[str, list[tuple[float, float]]] = {"a": [], "b": []}

    class Slow(PyLag):
        def step(self, t, dt):
            begin = time.monotonic()
            time.sleep(0.2)
            super().step(t, dt)
            spans[self.name].append((begin, time.monotonic()))

    endpoint_b = f"tcp/127.0.0.1:{_another_free_port()}"
    with ParticipantServer(lambda run: Slow("a"), "a", endpoint=endpoint), \
            ParticipantServer(lambda run: Slow("b"), "b", endpoint=endpoint_b):
        a = RemoteParticipant.at("a", endpoint, run_id="p", timeout_s=30.0)
        b = RemoteParticipant.at("b", endpoint_b, run_id="p", timeout_s=30.0)
        for p in (a, b):
            p.setup(0.0, {})
        for k in range(3):
            a.start_step(k * 0.1, 0.1)
            b.start_step(k * 0.1, 0.1)
            a.finish_step()
            b.finish_step()
        assert a.get_outputs()["n_steps"] == b.get_outputs()["n_steps"] == 3
        a.terminate()
        b.terminate()
    for (a_begin, a_end), (b_begin, b_end) in zip(spans["a"], spans["b"], strict=True):
        assert b_begin < a_end and a_begin < b_end  # the two steps ran at the same time


def _another_free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_step_error_names_participant_call_and_time(served_lag, endpoint):
    remote = RemoteParticipant.at("lag", endpoint, run_id="r2", timeout_s=30.0)
    remote.setup(0.0, {})
    dt = 0.1
    for k in range(5):
        remote.step(k * dt, dt)
    with pytest.raises(ParticipantError) as info:
        remote.step(5 * dt, dt)  # fail_at_s = 0.5
    err = info.value
    assert err.participant == "lag" and err.call == "step"
    assert err.time == pytest.approx(0.5)
    assert "failed on purpose" in err.detail and endpoint in err.detail
    remote.terminate()


def test_calls_before_setup_are_refused_clearly(served_lag, endpoint):
    remote = RemoteParticipant.at("lag", endpoint, run_id="r3", timeout_s=30.0)
    with pytest.raises(ParticipantError, match="not set up: call setup first") as info:
        remote.step(0.0, 0.1)
    assert info.value.participant == "lag"
    remote.close()


def test_nothing_served_gives_an_error_naming_participant_and_endpoint(endpoint):
    remote = RemoteParticipant.at("ghost", endpoint, run_id="r4", timeout_s=0.3)
    started = time.monotonic()
    with pytest.raises(ParticipantError) as info:
        remote.variables()
    assert time.monotonic() - started < 5.0
    assert info.value.participant == "ghost" and info.value.call == "connect"
    assert endpoint in str(info.value) and "cosim serve" in str(info.value)
    remote.close()


def test_set_inputs_then_get_outputs_without_a_step_reaches_the_server(endpoint):
    """A direct-feedthrough participant's outputs follow its inputs at once, remote or not."""

    class Gain(PyLag):
        def get_outputs(self):
            return {"y": 3.0 * self.u, "n_steps": self.n_steps}

    with ParticipantServer(lambda run: Gain("gain"), "gain", endpoint=endpoint):
        remote = RemoteParticipant.at("gain", endpoint, run_id="r5", timeout_s=30.0)
        remote.setup(0.0, {})
        remote.set_inputs({"u": 1.5})
        assert remote.get_outputs()["y"] == 4.5
        remote.terminate()


def test_save_and_load_state_round_trip(served_lag, endpoint):
    remote = RemoteParticipant.at("lag", endpoint, run_id="r6", timeout_s=30.0)
    remote.setup(0.0, {})
    remote.set_inputs({"u": 1.0})
    for k in range(3):
        remote.step(k * 0.1, 0.1)
    saved = remote.save_state()
    y3 = remote.get_outputs()["y"]
    remote.step(0.3, 0.1)
    assert remote.get_outputs()["y"] != y3
    remote.load_state(saved)
    assert remote.get_outputs() == {"y": y3, "n_steps": 3}
    remote.terminate()


def test_outputs_are_published_for_live_subscribers(served_lag, endpoint):
    samples: list[tuple[str, float, dict]] = []
    server = served_lag[0]
    with OutputsWatcher(endpoint, lambda p, t, out: samples.append((p, t, out)), run="r7"):
        probe = server._session.declare_publisher("cosim/r7/lag/outputs")
        deadline = time.monotonic() + 10.0
        while not probe.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)  # until the server's session knows the subscription
        probe.undeclare()
        remote = RemoteParticipant.at("lag", endpoint, run_id="r7", timeout_s=30.0)
        remote.setup(0.0, {})
        remote.set_inputs({"u": 1.0})
        for k in range(4):
            remote.step(k * 0.1, 0.1)
        last = remote.get_outputs()
        remote.terminate()
        deadline = time.monotonic() + 5.0
        while len(samples) < 5 and time.monotonic() < deadline:
            time.sleep(0.02)
    assert [s[2]["n_steps"] for s in samples] == [0, 1, 2, 3, 4]  # setup, then every step
    assert {s[0] for s in samples} == {"lag"}
    assert samples[-1][1] == pytest.approx(0.4) and samples[-1][2] == last


def test_a_new_setup_after_terminate_gets_a_fresh_participant(served_lag, endpoint):
    for run in ("a", "b"):
        remote = RemoteParticipant.at("lag", endpoint, run_id=run, timeout_s=30.0)
        remote.setup(0.0, {})
        remote.step(0.0, 0.1)
        assert remote.get_outputs()["n_steps"] == 1
        remote.terminate()
    assert len(served_lag[1]) == 2 and all(p.terminated for p in served_lag[1])


def test_zenoh_failure_becomes_our_error():
    from cosim.transport.session import TransportError, zenoh_call

    with pytest.raises(TransportError, match="declaring"):
        zenoh_call(lambda: zenoh.KeyExpr("cosim//bad"), what="declaring a key")


def test_a_master_that_vanished_without_terminate_does_not_block_the_next(served_lag, endpoint):
    first = RemoteParticipant.at("lag", endpoint, run_id="crashed", timeout_s=30.0)
    first.setup(0.0, {})
    first.step(0.0, 0.1)
    first.close()  # as if the master died: no terminate reached the server
    second = RemoteParticipant.at("lag", endpoint, run_id="next", timeout_s=30.0)
    second.setup(0.0, {})
    second.step(0.0, 0.1)
    assert second.get_outputs()["n_steps"] == 1
    second.terminate()
    built = served_lag[1]
    assert len(built) == 2 and built[0].terminated and built[1].terminated


def test_a_server_bound_to_a_run_answers_only_that_run(endpoint):
    with ParticipantServer(lambda run: PyLag("lag"), "lag", endpoint=endpoint, run="mine"):
        other = RemoteParticipant.at("lag", endpoint, run_id="theirs", timeout_s=0.3)
        with pytest.raises(ParticipantError, match="nothing serves cosim/theirs/lag/"):
            other.variables()
        other.close()
        mine = RemoteParticipant.at("lag", endpoint, run_id="mine", timeout_s=30.0)
        assert "y" in {v.name for v in mine.variables()}
        mine.close()


def test_a_second_run_takes_over_and_the_first_is_told(served_lag, endpoint):
    first = RemoteParticipant.at("lag", endpoint, run_id="first", timeout_s=30.0)
    second = RemoteParticipant.at("lag", endpoint, run_id="second", timeout_s=30.0)
    first.setup(0.0, {})
    first.step(0.0, 0.1)
    second.setup(0.0, {})
    with pytest.raises(ParticipantError, match="run 'second' set this served participant up after"):
        first.step(0.1, 0.1)
    first.terminate()  # must not terminate the participant of the second run
    second.step(0.0, 0.1)
    assert second.get_outputs()["n_steps"] == 1
    second.terminate()
    built = served_lag[1]
    assert len(built) == 2 and built[0].terminated and built[1].terminated


def test_a_master_that_dies_leaves_nothing_set_up_on_the_server(served_lag, endpoint):
    """Its liveliness token goes with its session: the server terminates the participant itself."""
    remote = RemoteParticipant.at("lag", endpoint, run_id="dies", timeout_s=30.0)
    remote.setup(0.0, {})
    remote.step(0.0, 0.1)
    built = served_lag[1]
    assert not built[0].terminated
    remote.close()  # the session ends as a killed process's would, without terminate
    deadline = time.monotonic() + 10.0
    while not built[0].terminated and time.monotonic() < deadline:
        time.sleep(0.01)
    assert built[0].terminated


def test_a_server_gone_between_steps_is_named_at_once(endpoint):
    """The server closes after a step: the next step fails at once (the step publisher no longer
    matches anything), long before timeout_s, naming participant, call and time."""
    server = ParticipantServer(lambda run: PyLag("lag"), "lag", endpoint=endpoint).start()
    remote = RemoteParticipant.at("lag", endpoint, run_id="gone", timeout_s=30.0)
    try:
        remote.setup(0.0, {})
        remote.step(0.0, 0.1)
        server.close()
        started = time.monotonic()
        with pytest.raises(ParticipantError, match="stopped or died") as info:
            remote.step(0.1, 0.1)  # sent before or after the master has seen the link close
        assert time.monotonic() - started < 10.0
        assert (info.value.participant, info.value.call) == ("lag", "step")
        assert info.value.time == pytest.approx(0.1)
    finally:
        remote.terminate()  # the server is gone: must not raise
        server.close()


def test_a_bad_endpoint_is_refused_when_built_naming_the_participant():
    with pytest.raises(ParticipantError) as info:
        RemoteParticipant.at("dem", "localhost:7447")
    assert info.value.participant == "dem"
    assert "transport.endpoint" in str(info.value) and "tcp/HOST:PORT" in str(info.value)


def test_a_server_started_after_the_master_is_found(endpoint):
    """The master may come up first: it retries the connection until timeout_s."""
    import threading

    servers: list[ParticipantServer] = []

    def start_late() -> None:
        time.sleep(0.5)
        servers.append(ParticipantServer(lambda run: PyLag("late"), "late", endpoint=endpoint).start())

    starter = threading.Thread(target=start_late)
    starter.start()
    remote = RemoteParticipant.at("late", endpoint, run_id="late", timeout_s=20.0)
    try:
        assert "y" in {v.name for v in remote.variables()}
    finally:
        starter.join()
        remote.close()
        for server in servers:
            server.close()


class _BigLag(PyLag):
    """A PyLag with a 2 MB saved state, and a String output that grows past 64 KiB once u > 5."""

    pad = bytes(range(256)) * 8192  # 2 MiB

    def variables(self) -> list[Variable]:
        return [*super().variables(), Variable("note", "output", "String", start="")]

    def get_outputs(self) -> dict:
        return {**super().get_outputs(), "note": "x" * (100_000 if self.u > 5 else 3)}

    def save_state(self) -> bytes:
        return pickle.dumps((super().save_state(), self.pad))

    def load_state(self, state: bytes) -> None:
        inner, pad = pickle.loads(state)
        assert pad == self.pad
        super().load_state(inner)


def test_big_states_travel_and_a_step_too_big_for_the_low_latency_link_is_named(endpoint):
    with ParticipantServer(lambda run: _BigLag("big"), "big", endpoint=endpoint):
        remote = RemoteParticipant.at("big", endpoint, run_id="r9", timeout_s=10.0)
        try:
            remote.setup(0.0, {})
            remote.set_inputs({"u": 1.0})
            remote.step(0.0, 0.1)
            saved = remote.save_state()  # over the normal session: 2 MiB do not fit one low-latency batch
            assert len(saved) > 2 * 2**20
            y1 = remote.get_outputs()["y"]
            remote.step(0.1, 0.1)
            remote.load_state(saved)
            assert remote.get_outputs() == {"y": y1, "n_steps": 1, "note": "xxx"}
            remote.set_inputs({"u": 10.0})
            with pytest.raises(ParticipantError, match=r"'big': step failed at t=0\.2 s: its reply takes "
                               r"1000\d\d bytes, more than the 65000 a step's message may carry"):
                remote.step(0.1, 0.1)
        finally:
            remote.terminate()
