"""Particle frames of the DEM FMU: the wire format, and a real zenoh subscriber on loopback.

    ParticlePublisher --tcp/127.0.0.1:PORT--> zenoh subscriber (cosim/<run>/<participant>/particles)
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
import zenoh

from fmu.particle_stream import ParticlePublisher, decode_frame, encode_frame, particles_key


def test_frame_round_trip_keeps_time_and_float32_positions() -> None:
    rng = np.random.default_rng(1)
    pos = rng.uniform(-2.0, 4.0, size=(1234, 3))
    t, back = decode_frame(encode_frame(0.125, pos))
    assert t == 0.125
    assert back.shape == (1234, 3) and back.dtype == np.float32
    np.testing.assert_allclose(back, pos, rtol=0, atol=4e-7)  # float32 at |x| <= 4 m
    with pytest.raises(ValueError, match="not a particle frame"):
        decode_frame(b"XXXX" + encode_frame(0.0, pos)[4:])
    with pytest.raises(ValueError, match="announces 1234 particles"):
        decode_frame(encode_frame(0.0, pos)[:-12])


def test_rate_sets_the_frames_per_simulated_second() -> None:
    pub = ParticlePublisher("r", "dem", "", rate_hz=0.0)
    assert not pub.enabled and not pub.maybe_publish(1.0, lambda: np.zeros((1, 3)))
    with pytest.raises(ValueError, match="particles_rate_hz"):
        ParticlePublisher("r", "dem", "", rate_hz=-1.0)


def test_frames_arrive_at_a_zenoh_subscriber(free_tcp_port: int) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port}"
    config = {"mode": "peer", "listen": {"endpoints": [endpoint]},
              "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    received: list[tuple[float, np.ndarray]] = []
    got = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        received.append(decode_frame(bytes(sample.payload.to_bytes())))
        got.set()

    viewer = zenoh.open(zenoh.Config.from_json5(json.dumps(config)))
    sub = viewer.declare_subscriber(particles_key("run7", "dem"), on_sample)
    pub = ParticlePublisher("run7", "dem", endpoint, rate_hz=50.0)  # a frame every 0.02 s
    pos = np.arange(30.0).reshape(10, 3)
    try:
        t_sim, published = 0.0, 0
        deadline = time.monotonic() + 10.0
        while not got.is_set() and time.monotonic() < deadline:  # until the peers have met
            published += pub.maybe_publish(t_sim, lambda: pos)
            t_sim += 0.01  # half the frame period: every other call publishes
            got.wait(0.05)
        assert got.is_set(), "no particle frame reached the subscriber within 10 s"
        assert published <= int(t_sim / 0.02) + 1
        t_frame, frame = received[0]
        assert frame.shape == (10, 3)
        np.testing.assert_array_equal(frame, pos.astype(np.float32))
        assert abs(t_frame / 0.02 - round(t_frame / 0.02)) < 1e-6  # frames lie on the 50 Hz grid
    finally:
        pub.close()
        sub.undeclare()
        viewer.close()
