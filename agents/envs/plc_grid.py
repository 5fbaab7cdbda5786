"""The grid task (4.6.1) reached ONLY through the PLC's RL handshake data block, over S7 or OPC UA.

The environment never touches the PLC's memory or program: over S7 one agent step is ONE write
of the agent's block (DB100 bytes 0..43: action_seq + 1, advance = k lock-step scans, command,
seed, action) and ONE read of the PLC's block (bytes 44..127: state_seq, reward, done, safe,
state); over OPC UA it is one call of the ``PLC/RlStep`` method. The PLC runs in virtual-time
lock-step: the write is acknowledged after its k scans, so the read sees the finished step.
If a step takes longer (a program with ``move_time_s``), the environment advances again until
``state_seq`` catches up. ``safe`` (the PLC's end-of-episode safe state) is kept after every
exchange; trainers check it before they update the policy (4.6: never mid-episode).
"""

from __future__ import annotations

import struct
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.envs.grid import grid_observation_space, step_info
from plc_emulator.errors import PlcError
from plc_emulator.programs.grid_task import MOVES
from plc_emulator.programs.handshake import ACTION_VEC, CMD_RESET, CMD_STEP, READ_BLOCK, WRITE_BLOCK

Protocol = Literal["s7", "opcua"]
_WRITE = struct.Struct(f">iiiii{ACTION_VEC}f")  # action_seq, advance, command, seed, action, action_vec
_HEAD = struct.Struct(
    ">ifBxhii"
)  # state_seq, reward, flags (done, safe, truncated), state_len, episode, step
_SEED_ZERO = 2**31 - 1  # rl.seed 0 means "keep the stream": a gymnasium seed of 0 is sent as this


class _S7Handshake:
    """Two S7 round trips per step over python-snap7."""

    def __init__(self, address: str, db: int, rack: int = 0, slot: int = 1):
        import snap7

        from plc_emulator.host import split_host_port

        host, port = split_host_port(address, "address")
        self.client = snap7.Client()
        try:
            self.client.connect(host, rack, slot, port)
        except Exception as exc:  # snap7 raises RuntimeError with its own text
            raise PlcError(
                f"PLC grid env: cannot reach the S7 server at {address} ({exc}); start it with "
                "`cosim plc serve plc_emulator/programs/grid_task.yaml --s7 HOST:PORT`"
            ) from exc
        self.db = db
        self.seq = struct.unpack(">i", self.client.db_read(db, 0, 4))[0]

    def exchange(
        self, command: int, seed: int, action: int, k: int
    ) -> tuple[int, int, float, int, list[float]]:
        self.seq += 1
        self.client.db_write(
            self.db,
            WRITE_BLOCK[0],
            bytearray(_WRITE.pack(self.seq, k, command, seed, action, *([0.0] * ACTION_VEC))),
        )
        return self.seq, *self.read()

    def read(self) -> tuple[int, float, int, list[float]]:
        data = self.client.db_read(self.db, *READ_BLOCK)
        state_seq, reward, flags, n, _, _ = _HEAD.unpack_from(data, 0)
        return state_seq, reward, flags, list(struct.unpack_from(f">{n}f", data, 20))

    def advance(self, k: int) -> None:
        self.client.db_write(self.db, 4, bytearray(struct.pack(">i", k)))

    def close(self) -> None:
        self.client.disconnect()


class _OpcUaHandshake:
    """One ``PLC/RlStep`` method call per step over asyncua's sync client."""

    def __init__(self, url: str, namespace: str):
        from asyncua import sync, ua

        self.ua = ua
        self.client = sync.Client(url, timeout=10)
        try:
            self.client.connect()
        except Exception as exc:  # asyncua raises OSError / TimeoutError / UaError
            raise PlcError(
                f"PLC grid env: cannot reach the OPC UA server at {url} ({exc}); start it with "
                "`cosim plc serve plc_emulator/programs/grid_task.yaml --opcua URL`"
            ) from exc
        self.ns = self.client.get_namespace_index(namespace)
        self.plc = self.client.get_node(ua.NodeId("PLC", self.ns))
        self.method = ua.NodeId("RlStep", self.ns)
        self.seq = int(self.client.get_node(ua.NodeId("rl.action_seq", self.ns)).read_value())

    def exchange(
        self, command: int, seed: int, action: int, k: int
    ) -> tuple[int, int, float, int, list[float]]:
        ua = self.ua
        self.seq += 1
        state_seq, reward, done, safe, state = self.plc.call_method(
            self.method,
            ua.Variant(command, ua.VariantType.Int32),
            ua.Variant(seed, ua.VariantType.Int32),
            ua.Variant(action, ua.VariantType.Int32),
            ua.Variant([0.0] * ACTION_VEC, ua.VariantType.Float),
            ua.Variant(k, ua.VariantType.UInt32),
        )
        truncated = (
            bool(self.client.get_node(ua.NodeId("rl.truncated", self.ns)).read_value()) if done else False
        )
        return self.seq, state_seq, reward, int(done) | int(safe) << 1 | int(truncated) << 2, list(state)

    def read(self) -> tuple[int, float, int, list[float]]:
        vals = self.client.read_values(
            [
                self.client.get_node(self.ua.NodeId(f"rl.{n}", self.ns))
                for n in ("state_seq", "reward", "done", "safe", "truncated", "state_len", "state")
            ]
        )
        flags = int(vals[2]) | int(vals[3]) << 1 | int(vals[4]) << 2
        return int(vals[0]), float(vals[1]), flags, list(vals[6])[: int(vals[5])]

    def advance(self, k: int) -> None:
        self.plc.call_method(
            self.ua.NodeId("Advance", self.ns), self.ua.Variant(k, self.ua.VariantType.UInt32)
        )

    def close(self) -> None:
        self.client.disconnect()


class PlcGridEnv(gym.Env):
    """The grid task on a (soft-)PLC, seen through its handshake block only.

    ``address`` is ``HOST:PORT`` for S7 or ``opc.tcp://HOST:PORT`` for OPC UA; ``scans_per_step``
    is the k of the lock-step write (1 for the grid program's one-scan actions).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        address: str,
        protocol: Protocol = "s7",
        size: tuple[int, int, int] = (400, 200, 100),
        target_reward: float = 1000.0,
        db: int = 100,
        scans_per_step: int = 1,
        namespace: str = "urn:dem-cosim:plc:grid_task",
        max_catch_up: int = 10_000,
    ):
        if protocol not in ("s7", "opcua"):
            raise ValueError(f"PlcGridEnv: protocol {protocol!r} unknown; choose s7 or opcua")
        self.protocol = protocol
        self.link = _S7Handshake(address, db) if protocol == "s7" else _OpcUaHandshake(address, namespace)
        self.observation_space = grid_observation_space(tuple(int(v) for v in size))  # type: ignore[arg-type]
        self.action_space = spaces.Discrete(len(MOVES))
        self.target_reward, self.k, self.max_catch_up = (
            float(target_reward),
            int(scans_per_step),
            max_catch_up,
        )
        self.safe = True
        """The PLC's end-of-episode safe state after the last exchange (policy updates allowed)."""
        self.steps = 0
        self._done = True

    def _exchange(self, command: int, seed: int, action: int) -> tuple[list[float], float, int]:
        seq, state_seq, reward, flags, state = self.link.exchange(command, seed, action, self.k)
        tries = 0
        while state_seq != seq:  # the program needs more scans (a move in progress): advance until done
            tries += 1
            if tries > self.max_catch_up:
                raise PlcError(
                    f"PLC grid env: request {seq} not completed after {tries * self.k} extra scans "
                    f"(state_seq {state_seq}); is the PLC in RUN with the grid program?"
                )
            self.link.advance(self.k)
            state_seq, reward, flags, state = self.link.read()
        self.safe = bool(flags & 2)
        return state, float(reward), flags

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        wire_seed = 0 if seed is None else (int(seed) % (2**31 - 1) or _SEED_ZERO)
        state, _, flags = self._exchange(CMD_RESET, wire_seed, 0)
        if flags & 1 or len(state) != 3:
            raise PlcError(
                f"PLC grid env: the PLC answered a reset with done={bool(flags & 1)} and "
                f"{len(state)} state values (want 3): is it running the grid task program?"
            )
        self._done, self.steps = False, 0
        return np.asarray(state, dtype=np.float32), {"position": tuple(state)}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._done:
            raise RuntimeError("PlcGridEnv: the episode is over; call reset before using step")
        if not self.action_space.contains(action):
            raise ValueError(
                f"PlcGridEnv: action {action!r} is not one of 0..5 (0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z)"
            )
        state, reward, flags = self._exchange(CMD_STEP, 0, int(action))
        self.steps += 1
        done, truncated = bool(flags & 1), bool(flags & 4)
        terminated = done and not truncated
        self._done = done
        info: dict[str, Any] = step_info(state, reward, terminated, self.target_reward)
        info["safe"] = self.safe
        return np.asarray(state, dtype=np.float32), reward, terminated, truncated, info

    def close(self) -> None:
        link = getattr(self, "link", None)
        if link is not None:
            link.close()
            self.link = None  # type: ignore[assignment]
