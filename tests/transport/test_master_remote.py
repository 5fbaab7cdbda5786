"""The master with participants served over zenoh by `cosim serve` in other processes.

    msd (issue 2, 6b):   [mass1] local  <== x1, v1 / F_c ==>  [mass2] served over zenoh
    kill (issue 2, 6d):  [src] local --u--> [lag] served over zenoh, SIGKILLed at t = 0.5 s
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from transport.served import LAG_PARTICIPANT, write_yaml

from cosim.master import Cosimulation
from cosim.recorders import MemoryRecorder

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def endpoint(free_tcp_port: int) -> str:
    return f"tcp/127.0.0.1:{free_tcp_port}"


def _msd_scenario(tmp_path: Path, algorithm: str, remote_endpoint: str | None) -> Path:
    """scenarios/msd_jacobi.yaml with absolute sources; mass2 over zenoh if an endpoint is given."""
    data = yaml.safe_load((REPO / "scenarios" / "msd_jacobi.yaml").read_text())
    data["algorithm"] = algorithm
    data["stop_time"] = 6.0  # s: past the event at 5 s
    for p in data["participants"]:
        p["source"] = str((REPO / "scenarios" / p["source"]).resolve())
    if remote_endpoint is not None:
        mass2 = data["participants"][1]
        mass2["transport"] = {"kind": "zenoh", "endpoint": remote_endpoint, "timeout_s": 30.0}
        served = {k: mass2[k] for k in ("name", "kind", "source")}
        write_yaml(tmp_path / "mass2.yaml", served)  # its parameters come from the master's scenario
    suffix = "remote" if remote_endpoint else "local"
    return write_yaml(tmp_path / f"msd_{algorithm}_{suffix}.yaml", data)


def _run(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    rec = MemoryRecorder()
    sim = Cosimulation.from_file(path, recorders=[rec])
    summary = sim.run()
    assert summary.status == "ok"
    return sim.recorded_names, rec.time, np.column_stack([rec[n] for n in sim.recorded_names])


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_msd_with_one_fmu_served_over_zenoh_equals_in_process(tmp_path, serve, endpoint, algorithm):
    remote_yaml = _msd_scenario(tmp_path, algorithm, endpoint)
    served = serve(tmp_path / "mass2.yaml", endpoint)
    names_r, t_r, remote = _run(remote_yaml)
    assert served.stop() == 0
    names_l, t_l, local = _run(_msd_scenario(tmp_path, algorithm, None))
    assert names_r == names_l == ["mass1.x1", "mass2.x2", "mass2.F_c"]
    assert len(t_r) == 601 and np.array_equal(t_r, t_l)
    assert np.array_equal(remote, local)  # identical, not merely close
    assert np.ptp(remote[:, 1]) > 0.1  # mass 2 really moved: the coupling went over the wire


def test_cosim_run_with_a_remote_participant_killed_mid_run(tmp_path, serve, endpoint):
    """Non-zero exit, an error naming the participant, and the steps before the kill on disk."""
    write_yaml(tmp_path / "lag.yaml", {"name": "lag", "kind": "python",
                                       "source": f"{LAG_PARTICIPANT}:make_lag", "options": {"die_at_s": 0.5}})
    scenario = write_yaml(tmp_path / "killed.yaml", {
        "name": "killed", "start_time": 0.0, "stop_time": 1.0, "step_size": 0.01, "algorithm": "jacobi",
        "participants": [
            {"name": "src", "kind": "fmu", "source": str(_lag_fmu_path(tmp_path)), "parameters": {"T": 0.05}},
            {"name": "lag", "kind": "python", "source": f"{LAG_PARTICIPANT}:make_lag",
             "transport": {"kind": "zenoh", "endpoint": endpoint, "timeout_s": 30.0}},
        ],
        "connections": [{"from": "src.y", "to": "lag.u"}],
        "events": [{"time": 0.0, "variable": "src.u", "action": "set", "value": 1.0}],
        "recording": {"variables": ["src.y", "lag.y", "lag.n_steps"], "every": 1, "format": "csv"},
    })
    served = serve(tmp_path / "lag.yaml", endpoint)
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scenario), "--quiet",
                           "--results", str(tmp_path / "results")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert "participant 'lag'" in proc.stderr and "stopped or died" in proc.stderr
    assert served.proc.wait(timeout=10) < 0  # killed by its own SIGKILL
    (run_dir,) = (tmp_path / "results" / "killed").iterdir()
    assert json.loads((run_dir / "run.json").read_text())["status"] == "failed"
    with (run_dir / "timeseries.csv").open() as f:
        rows = list(csv.DictReader(f))
    times = [float(r["time"]) for r in rows]
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.5)  # every step before the one that died
    assert len(rows) == 51 and int(rows[-1]["lag.n_steps"]) == 50


def _lag_fmu_path(tmp_path: Path) -> Path:
    from resources.lag_fmu import build_lag_fmu

    return build_lag_fmu(tmp_path / "fmus")


def test_reset_reruns_a_remote_participant_from_scratch(tmp_path, endpoint):
    """The RL environments reset the same Cosimulation again and again: each reset sets the
    served participant up afresh and the episode repeats exactly."""
    from transport.lag_participant import PyLag

    from cosim.transport.zenoh_server import ParticipantServer

    scenario = write_yaml(tmp_path / "reset.yaml", {
        "name": "reset", "start_time": 0.0, "stop_time": 1.0, "step_size": 0.1, "algorithm": "jacobi",
        "participants": [{"name": "lag", "kind": "python", "source": f"{LAG_PARTICIPANT}:make_lag",
                          "parameters": {"y0": 1.0},
                          "transport": {"kind": "zenoh", "endpoint": endpoint, "timeout_s": 10.0}}],
        "connections": [],
    })
    built: list[PyLag] = []

    def factory(run_id: str) -> PyLag:
        built.append(PyLag("lag", T=0.2))
        return built[-1]

    with ParticipantServer(factory, "lag", endpoint=endpoint):
        sim = Cosimulation.from_file(scenario)
        episodes = []
        for _ in range(3):
            sim.reset()
            episodes.append(sim.advance(0.5)["lag.y"])
        sim.close()
    assert episodes[0] == episodes[1] == episodes[2] == pytest.approx(np.exp(-0.5 / 0.2), rel=1e-12)
    assert len(built) == 3 and all(p.terminated for p in built)
