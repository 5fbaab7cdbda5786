"""The wire format and the zenoh session defaults."""

from __future__ import annotations

import json
import math

import pytest

from cosim.errors import ParticipantError
from cosim.participant import Variable
from cosim.transport import protocol
from cosim.transport.session import (
    COSIM_RUNTIME_ENV,
    RUNTIME,
    RUNTIME_ENV,
    TransportError,
    check_endpoint,
    check_key_chunk,
    is_loopback,
    key,
    session_config,
    use_runtime,
)


def test_values_keep_type_and_every_bit():
    values = {"x": 0.1, "tiny": 5e-324, "big": 1.7976931348623157e308, "inf": math.inf,
              "n": -3, "flag": True, "s": "ok", "blob": b"\x00\xff"}
    back = protocol.unpack(protocol.pack([0.3, 1e-3, values]))
    assert back[2] == values
    assert [type(v) for v in back[2].values()] == [type(v) for v in values.values()]
    assert math.isnan(protocol.unpack(protocol.pack(math.nan)))


def test_variables_round_trip_and_ignore_unknown_fields():
    var = Variable("T", "parameter", "Real", unit="s", start=0.1, description="time constant", required=True)
    wire = protocol.variable_to_wire(var)
    assert protocol.variable_from_wire(protocol.unpack(protocol.pack(wire))) == var
    assert protocol.variable_from_wire({**wire, "added_later": 1}) == var


def test_error_payloads_carry_call_detail_and_time():
    err = protocol.error_from_payload(protocol.error_payload(
        ParticipantError("p", "fmi2DoStep", "status error", 1.25), "step", 1.0))
    assert (err["call"], err["detail"], err["time"]) == ("fmi2DoStep", "status error", 1.25)
    other = protocol.error_from_payload(protocol.error_payload(KeyError("u"), "set", 0.5))
    assert (other["call"], other["detail"], other["time"]) == ("set", "KeyError: 'u'", 0.5)
    assert protocol.error_from_payload(b"Timeout") == {"type": "zenoh", "call": None,
                                                      "detail": "Timeout", "time": None}


def test_session_defaults_are_peer_loopback_and_no_scouting():
    config = session_config(listen=["tcp/127.0.0.1:7447"])
    assert json.loads(config.get_json("mode")) == "peer"
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("scouting/gossip/enabled")) is False
    client = session_config(connect=["tcp/127.0.0.1:7447"])
    assert json.loads(client.get_json("listen/endpoints")) == []  # zenoh's own default: every interface


@pytest.mark.parametrize("endpoint, loopback", [
    ("tcp/127.0.0.1:7447", True), ("tcp/localhost:1", True), ("tcp/[::1]:7447", True),
    ("tcp/0.0.0.0:7447", False), ("tcp/10.0.0.5:7447", False),
])
def test_loopback_is_told_apart(endpoint, loopback):
    assert check_endpoint(endpoint) == endpoint
    assert is_loopback(endpoint) is loopback


@pytest.mark.parametrize("bad", ["127.0.0.1:7447", "tcp/127.0.0.1", "", "http://x:1"])
def test_bad_endpoints_say_how_to_write_one(bad):
    with pytest.raises(TransportError, match="tcp/HOST:PORT"):
        check_endpoint(bad)


def test_key_expressions_and_their_chunks():
    assert key("run-1", "dem", "step") == "cosim/run-1/dem/step"
    for bad in ("a/b", "*", "", "x$"):
        with pytest.raises(TransportError, match="key expression"):
            check_key_chunk(bad, "run id")


def test_use_runtime_sets_ours_keeps_the_users_and_zenohs_on_request(monkeypatch):
    """Only os.environ is touched here: zenoh reads it at a process's first session (test_serve checks
    a served process's threads)."""
    monkeypatch.delenv(RUNTIME_ENV, raising=False)
    monkeypatch.delenv(COSIM_RUNTIME_ENV, raising=False)
    assert use_runtime() == RUNTIME
    assert RUNTIME.startswith("(rx: (worker_threads: 2)") and "tx:" not in RUNTIME  # keep-alives apart
    monkeypatch.setenv(RUNTIME_ENV, "(rx: (worker_threads: 1))")
    assert use_runtime() == "(rx: (worker_threads: 1))"  # the user's own wins
    monkeypatch.delenv(RUNTIME_ENV)
    monkeypatch.setenv(COSIM_RUNTIME_ENV, "zenoh")
    assert use_runtime() is None
    assert RUNTIME_ENV not in __import__("os").environ
    monkeypatch.setenv(COSIM_RUNTIME_ENV, "fast")
    with pytest.raises(TransportError, match="COSIM_ZENOH_RUNTIME='fast': leave it unset"):
        use_runtime()
