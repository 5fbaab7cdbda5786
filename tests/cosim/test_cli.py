"""The `cosim` command line as subprocesses with tiny budgets (issue 2, test f)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from cosim.recorders import read_series

REPO = Path(__file__).resolve().parents[2]
COSIM = [sys.executable, "-m", "cosim.cli"]


def cosim(*args: str, cache: Path, cwd: Path = REPO) -> subprocess.CompletedProcess:
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache)}
    return subprocess.run([*COSIM, *map(str, args)], capture_output=True, text=True, timeout=120,
                          cwd=cwd, env=env)


def test_run_builds_the_fmus_and_writes_the_results_folder(tmp_path):
    cache = tmp_path / "fresh_cache"  # as on a fresh clone: the pythonfmu scripts get built
    proc = cosim("run", "scenarios/msd_jacobi.yaml", "--stop-time", "0.2", "--results", tmp_path / "res",
                 "--quiet", cache=cache)
    assert proc.returncode == 0, proc.stderr
    (run_dir,) = (tmp_path / "res" / "msd_jacobi").iterdir()
    assert Path(proc.stdout.strip().splitlines()[-1]) == run_dir
    assert len(list(cache.glob("fmus/msd_mass*.fmu"))) == 2
    columns, data = read_series(run_dir / "timeseries.csv")
    assert columns == ["time", "mass1.x1", "mass2.x2", "mass2.F_c"]
    assert data.shape == (21, 4) and data[-1, 0] == 0.2
    as_run = yaml.safe_load((run_dir / "scenario.yaml").read_text())
    assert as_run["stop_time"] == 0.2
    assert as_run["participants"][0]["source"] == str(REPO / "fmu" / "examples" / "msd_mass1.py")
    again = cosim("validate", run_dir / "scenario.yaml", "--no-init", cache=cache)  # runs from anywhere
    assert again.returncode == 0, again.stdout
    info = json.loads((run_dir / "run.json").read_text())
    assert info["status"] == "ok" and info["steps"] == 20 and info["steps_per_s"] > 0
    assert info["versions"]["fmpy"] == "0.3.32"
    assert (run_dir / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_failed_run_exits_non_zero_and_keeps_the_steps_before(tmp_path, lag_fmu_path):
    scenario = tmp_path / "fails.yaml"
    scenario.write_text(yaml.safe_dump({
        "name": "fails", "stop_time": 1.0, "step_size": 0.1,
        "participants": [{"name": "lag", "kind": "fmu", "source": str(lag_fmu_path),
                          "parameters": {"fail_at": 0.45}, "start_values": {"u": 1.0}}],
    }))
    proc = cosim("run", scenario, "--results", tmp_path / "res", "-q", cache=tmp_path / "c")
    assert proc.returncode == 1
    assert "participant 'lag': fmi2DoStep failed at t=0.5 s: status" in proc.stderr
    (run_dir,) = (tmp_path / "res" / "fails").iterdir()
    info = json.loads((run_dir / "run.json").read_text())
    assert info["status"] == "failed" and "fmi2DoStep" in info["error"] and info["steps"] == 5
    _, data = read_series(run_dir / "timeseries.csv")
    np.testing.assert_allclose(data[:, 0], [0, 0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-12)
    assert (run_dir / "plot.png").is_file()


def example(name: str) -> dict:
    """A scenario of scenarios/ with its FMU sources made absolute (to be written elsewhere)."""
    data = yaml.safe_load((REPO / "scenarios" / f"{name}.yaml").read_text())
    for spec in data["participants"]:
        spec["source"] = str((REPO / "scenarios" / spec["source"]).resolve())
    return data


def test_validate_lists_problems_and_exits_one(tmp_path):
    data = example("msd_gauss_seidel")
    data["connections"][0]["to"] = "mass2.xx"
    data["stop_time"] = "soon"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    proc = cosim("validate", bad, cache=tmp_path / "c")
    assert proc.returncode == 1
    # a schema problem does not hide the problems found by building the rest: all at once
    assert "stop_time (line 5): Input should be a valid number" in proc.stdout
    assert "connections[0].to (line 33): no input 'xx' on participant 'mass2'" in proc.stdout
    assert "2 error(s)" in proc.stdout
    ok = cosim("validate", "scenarios/msd_gauss_seidel.yaml", cache=tmp_path / "c")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "ok (2 participants, 3 connections, 1 events, 1000 steps of 0.01 s, gauss-seidel" in ok.stdout


def test_validate_reports_unknown_variables_after_building(tmp_path):
    data = example("msd_jacobi")
    data["connections"][0]["to"] = "mass2.xx"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    proc = cosim("validate", bad, cache=tmp_path / "c")
    assert proc.returncode == 1
    assert "connections[0].to (line" in proc.stdout and "no input 'xx' on participant 'mass2'" in proc.stdout


def test_inspect_and_plot(tmp_path, lag_fmu_path, msd_fmus):
    proc = cosim("inspect", msd_fmus["mass2"], cache=tmp_path / "c")
    assert proc.returncode == 0, proc.stderr
    for name in ("kc", "x1", "F_c", "parameter", "input", "output"):
        assert name in proc.stdout
    assert "can get/set state: True" in proc.stdout
    script = cosim("inspect", "fmu/examples/msd_mass1.py", cache=tmp_path / "c")  # built first
    assert script.returncode == 0 and "MsdMass1 (FMI 2.0" in script.stdout and "F_c" in script.stdout
    missing = cosim("inspect", tmp_path / "none.fmu", cache=tmp_path / "c")
    assert missing.returncode == 1 and "no such file" in missing.stderr
    run = cosim("run", "scenarios/msd_jacobi.yaml", "--stop-time", "0.1", "--results", tmp_path / "r", "-q",
                cache=tmp_path / "c")
    run_dir = Path(run.stdout.strip().splitlines()[-1])
    (run_dir / "plot.png").unlink()
    replot = cosim("plot", run_dir, cache=tmp_path / "c")
    assert replot.returncode == 0 and (run_dir / "plot.png").stat().st_size > 1000
    nothing = cosim("plot", tmp_path, cache=tmp_path / "c")
    assert nothing.returncode == 1 and "no timeseries.csv" in nothing.stderr


def test_bad_scenario_file_is_a_clear_error_for_run(tmp_path):
    proc = cosim("run", tmp_path / "nope.yaml", "--results", tmp_path / "r", cache=tmp_path / "c")
    assert proc.returncode == 1 and "nope.yaml: (file): no such file" in proc.stderr


def _on_a_terminal(args: list[str], cache: Path) -> str:
    """Run `cosim` with stderr on a pseudo-terminal; return what the terminal showed."""
    import fcntl
    import pty
    import struct
    import termios

    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # rows, columns
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache), "COLUMNS": "120"}
    proc = subprocess.Popen([*COSIM, *args], stdout=subprocess.DEVNULL, stderr=follower, cwd=REPO, env=env)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:  # the terminal closed with the process
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=120)
    os.close(leader)
    assert proc.returncode == 0
    return b"".join(chunks).decode(errors="replace")


def test_progress_bar_on_a_terminal_only(tmp_path):
    args = ["run", "scenarios/msd_jacobi.yaml", "--stop-time", "2", "--results", str(tmp_path / "r")]
    shown = _on_a_terminal(args, tmp_path / "c")
    assert "200/200" in shown and "step/s" in shown  # count, rate and ETA (<mm:ss) of tqdm
    assert "<" in shown
    quiet = _on_a_terminal([*args, "--quiet"], tmp_path / "c")
    assert "200/200" not in quiet


def test_ctrl_c_keeps_the_results_so_far(tmp_path):
    import signal
    import time

    env = {**os.environ, "COSIM_CACHE_DIR": str(tmp_path / "c")}
    args = ["run", "scenarios/msd_jacobi.yaml", "--real-time", "--results", str(tmp_path / "r"), "-q"]
    proc = subprocess.Popen([*COSIM, *args], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list((tmp_path / "r").glob("msd_jacobi/*/timeseries.csv")) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)  # about 1 s of simulated time at real-time pace
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    (run_dir,) = (tmp_path / "r" / "msd_jacobi").iterdir()
    info = json.loads((run_dir / "run.json").read_text())
    assert info["status"] == "interrupted" and 0 < info["steps"] < 1000
    _, data = read_series(run_dir / "timeseries.csv")
    assert len(data) == info["steps"] + 1  # every step up to the interrupt, and t=0
    assert (run_dir / "plot.png").is_file()
