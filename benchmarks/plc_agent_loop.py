"""Agent steps per second of the RL-PLC loop: a PPO actor (numpy) on the grid task through DB100.

One agent step = one action chosen by the 3-64-6 actor + ONE S7 write (action, action_seq,
advance = 1 lock-step scan) + ONE S7 read (state, reward, done, safe). Measured with the soft-PLC
in this process and in another process (`cosim plc serve`), over OPC UA (one RlStep call) for
comparison, and against the Python twin without a PLC (the ceiling). Best of --repeats runs.

    .venv/bin/python benchmarks/plc_agent_loop.py [--steps 5000] [--repeats 3]
Ends with: BENCH agent_steps_per_s=... protocol=s7 ...
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.envs.grid import GridEnv  # noqa: E402
from agents.envs.plc_grid import PlcGridEnv  # noqa: E402
from agents.plc_training import GridAgent, GridPPOConfig  # noqa: E402
from plc_emulator.host import ServeOptions, SoftPlc  # noqa: E402

GRID_YAML = ROOT / "plc_emulator" / "programs" / "grid_task.yaml"


def agent_loop(env, agent: GridAgent, steps: int) -> float:
    """Agent steps per second over ``steps`` sampled actions (resets count as steps)."""
    obs, _ = env.reset(seed=1)
    t0 = time.perf_counter()
    for _ in range(steps):
        a, _ = agent.act(obs, greedy=False)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            obs, _ = env.reset()
    return steps / (time.perf_counter() - t0)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def best(fn, repeats: int) -> float:
    return max(fn() for _ in range(repeats))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    agent = GridAgent((400, 200, 100), GridPPOConfig())
    n, reps = args.steps, args.repeats
    python = best(lambda: agent_loop(GridEnv(), agent, n), reps)
    opts = ServeOptions(s7="127.0.0.1:0", opcua="opc.tcp://127.0.0.1:0")
    with SoftPlc(GRID_YAML, opts) as plc:
        env = PlcGridEnv(f"127.0.0.1:{plc.s7_address[1]}", "s7")
        s7_in = best(lambda: agent_loop(env, agent, n), reps)
        env.close()
        env = PlcGridEnv(plc.opcua_endpoint, "opcua")
        ua_in = best(lambda: agent_loop(env, agent, max(n // 10, 200)), reps)
        env.close()
    port = free_port()
    cmd = [sys.executable, "-m", "cosim.cli", "plc", "serve", str(GRID_YAML), "--s7", f"127.0.0.1:{port}"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        deadline = time.monotonic() + 60
        while True:  # wait for the server to accept connections
            try:
                env = PlcGridEnv(f"127.0.0.1:{port}", "s7")
                break
            except Exception:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise
                time.sleep(0.2)
        s7_out = best(lambda: agent_loop(env, agent, n), reps)
        env.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    print(f"Python twin, no PLC (ceiling):              {python:9.0f} agent steps/s")
    print(
        f"soft-PLC over S7, same process:             {s7_in:9.0f} agent steps/s"
        f"  ({s7_in / python:.3f} of twin)"
    )
    print(f"soft-PLC over S7, `cosim plc serve` process: {s7_out:9.0f} agent steps/s")
    print(
        f"soft-PLC over OPC UA (RlStep), same process: {ua_in:9.0f} agent steps/s"
        f"  (S7/OPC UA {s7_in / ua_in:.1f}x)"
    )
    print(
        f"BENCH agent_steps_per_s={s7_in:.0f} protocol=s7 s7_same_process={s7_in:.0f} "
        f"s7_other_process={s7_out:.0f} opcua_steps_per_s={ua_in:.0f} python_twin_steps_per_s={python:.0f}"
    )


if __name__ == "__main__":
    main()
