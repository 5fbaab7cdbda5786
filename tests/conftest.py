"""Shared pytest fixtures for every package's tests."""

from __future__ import annotations

import socket

import pytest
import zenoh  # noqa: F401  # before any pythonfmu FMU loads (see fmu/particle_stream.py)


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (servers in tests bind to it)."""
    return _free_tcp_port()
