"""`cosim validate` on a scenario whose served participant has no server (issue 2, session 2 item 2).

    [src] local --u--> [lag] transport: zenoh at tcp/127.0.0.1:PORT, where nothing listens
    -> a Problem at participants[1].transport.endpoint naming 'lag', the endpoint and `cosim serve`
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from transport.served import LAG_PARTICIPANT, lag_python_yaml, write_yaml

from cosim.build import VALIDATE_CONNECT_S

REPO = Path(__file__).resolve().parents[2]


def _scenario(tmp_path: Path, endpoint: str) -> Path:
    source = f"{LAG_PARTICIPANT}:make_lag"
    return write_yaml(tmp_path / "remote_lag.yaml", {
        "name": "remote_lag", "stop_time": 0.1, "step_size": 0.01,
        "participants": [
            {"name": "src", "kind": "python", "source": f"{REPO / 'tests' / 'cosim' / 'pyparts.py'}:double",
             "options": {"inputs": {"u": 0.5}, "outputs": {"y": 1.0}}},
            {"name": "lag", "kind": "python", "source": source,
             "transport": {"kind": "zenoh", "endpoint": endpoint, "timeout_s": 30.0}},
        ],
        "connections": [{"from": "src.y", "to": "lag.u"}],
    })


def _validate(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", "validate", str(path)], capture_output=True,
                          text=True, timeout=120, cwd=REPO)


def test_validate_names_the_unreachable_participant_its_endpoint_and_the_fix(tmp_path, free_tcp_port):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port}"  # nothing listens there
    proc = _validate(_scenario(tmp_path, endpoint))
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "Traceback" not in out
    problem = next(line for line in proc.stdout.splitlines() if "transport.endpoint" in line)
    assert problem.startswith(f"{tmp_path / 'remote_lag.yaml'}: participants[1].transport.endpoint")
    assert "'lag'" in problem and endpoint in problem
    assert f"cosim serve PARTICIPANT.yaml --endpoint {endpoint}" in problem
    # the short wait of validate, not the participant's timeout_s of 30 s
    assert f"after {VALIDATE_CONNECT_S:g} s" in problem
    assert "1 error(s)" in proc.stdout


def test_validate_succeeds_once_the_server_runs(tmp_path, free_tcp_port, serve):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port}"
    serve(lag_python_yaml(tmp_path), endpoint)
    proc = _validate(_scenario(tmp_path, endpoint))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ok (2 participants, 1 connections" in proc.stdout
