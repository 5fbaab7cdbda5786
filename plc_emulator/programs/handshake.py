"""The RL handshake data block: the reference's state file, action file and key file as one DB (4.6).

In the reference (Fig. 4.28) the agent writes an action file and then creates a key file;
the PLC performs the action, writes the state file (state, reward, done) and deletes the key
file. Here the files are two blocks of one data block and the key file is a pair of sequence
counters: the agent writes the action and then bumps ``action_seq``; "key file exists" is
``action_seq != state_seq``; the PLC executes the action, writes state, reward and done, and
sets ``state_seq = action_seq`` ("key file deleted"). Layout (``DB<n>``, default DB100)::

    agent -> PLC (bytes 0..43, one S7 write)   PLC -> agent (bytes 44..127, one S7 read)
     0 action_seq  DINT                          44 state_seq  DINT
     4 advance     DINT  lock-step: k scans      48 reward     REAL
     8 command     DINT  1 step, 2 reset         52.0 done  52.1 safe  52.2 truncated  BOOL
    12 seed        DINT  for reset (0: keep)     54 state_len  INT
    16 action      DINT  discrete action         56 episode    DINT
    20 action_vec  REAL[6] continuous action     60 step       DINT
                                                 64 state      REAL[16]

Lock-step in two round trips per agent step: ONE write of bytes 0..43 (action, command,
``action_seq + 1`` and ``advance = k``) makes the PLC run k scans before it acknowledges,
then ONE read of bytes 44..127 returns ``state_seq`` (== the new action_seq when the step is
complete), reward, done and state. Over OPC UA the same is one call of the ``RlStep`` method.
In free-running (real) time the agent polls the read block until ``state_seq`` matches.

A request is executed once; bumping ``action_seq`` again before ``state_seq`` has caught up
replaces the request being executed (the PLC completes only the newest one).

``safe`` is the end-of-episode safe state: the episode is over (or none has started) and
the plant is at rest. Policy updates are allowed only while ``safe`` is set (4.6: never
interrupt the PLC runtime mid-episode); the agent side checks it before it trains.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from plc_emulator.errors import PlcConfigError
from plc_emulator.image import ProcessImage, TagDef

STATE_MAX = 16
ACTION_VEC = 6
CMD_STEP, CMD_RESET = 1, 2
WRITE_BLOCK = (0, 44)
"""Start and size (bytes) of the agent's block."""
READ_BLOCK = (44, 84)
"""Start and size (bytes) of the PLC's block."""

_LAYOUT = (
    ("action_seq", "DBD0:DINT", "readwrite", None),
    ("advance", "DBD4:DINT", "readwrite", "advance"),
    ("command", "DBD8:DINT", "readwrite", None),
    ("seed", "DBD12:DINT", "readwrite", None),
    ("action", "DBD16:DINT", "readwrite", None),
    ("action_vec", f"DBD20:REAL[{ACTION_VEC}]", "readwrite", None),
    ("state_seq", "DBD44:DINT", "read", None),
    ("reward", "DBD48:REAL", "read", None),
    ("done", "DBX52.0:BOOL", "read", None),
    ("safe", "DBX52.1:BOOL", "read", None),
    ("truncated", "DBX52.2:BOOL", "read", None),
    ("state_len", "DBW54:INT", "read", None),
    ("episode", "DBD56:DINT", "read", None),
    ("step", "DBD60:DINT", "read", None),
    ("state", f"DBD64:REAL[{STATE_MAX}]", "read", None),
)


def handshake_tags(db: int = 100, prefix: str = "rl") -> list[TagDef]:
    """The tag table entries of the handshake block in ``DB<db>``."""
    return [
        TagDef.from_address(f"{prefix}.{name}", f"DB{db}.{addr}", access=access, trigger=trigger)  # type: ignore[arg-type]
        for name, addr, access, trigger in _LAYOUT
    ]


@dataclass
class StepResult:
    """What the PLC reports for one executed action."""

    state: Sequence[float]
    reward: float
    done: bool
    truncated: bool = False


class Handshake:
    """The PLC side of the handshake, called once per scan by a program.

    ``poll`` returns the command and action of a new request (``None`` when there is none or
    one is already being executed); ``publish`` writes the result and completes the request.
    """

    def __init__(self, image: ProcessImage, prefix: str = "rl"):
        g: Callable[[str], Callable] = lambda n: image.getter(f"{prefix}.{n}")  # noqa: E731
        s: Callable[[str], Callable] = lambda n: image.setter(f"{prefix}.{n}")  # noqa: E731
        self._action_seq, self._state_seq_get = g("action_seq"), g("state_seq")
        self._command, self._seed, self._action, self._action_vec = (
            g("command"),
            g("seed"),
            g("action"),
            g("action_vec"),
        )
        self._set = {
            n: s(n)
            for n in (
                "state_seq",
                "reward",
                "done",
                "safe",
                "truncated",
                "state_len",
                "episode",
                "step",
                "state",
            )
        }
        self._episode_get, self._step_get = g("episode"), g("step")
        self.busy_seq: int | None = None

    def poll(self) -> tuple[int, int, int, list[float]] | None:
        """(command, seed, action, action_vec) of a new request, or None."""
        seq = self._action_seq()
        if seq == self._state_seq_get() or seq == self.busy_seq:
            return None
        self.busy_seq = seq
        return int(self._command()), int(self._seed()), int(self._action()), list(self._action_vec())

    def publish(self, result: StepResult, new_episode: bool = False) -> None:
        """Write state, reward and done, count the step, then complete the request (state_seq)."""
        s = self._set
        n = min(len(result.state), STATE_MAX)
        state = list(result.state[:n]) + [0.0] * (STATE_MAX - n)
        s["state"](state)
        s["state_len"](n)
        s["reward"](result.reward)
        s["done"](result.done or result.truncated)
        s["truncated"](result.truncated)
        if new_episode:
            s["episode"](self._episode_get() + 1)
            s["step"](0)
        else:
            s["step"](self._step_get() + 1)
        if self.busy_seq is not None:
            s["state_seq"](self.busy_seq)
        self.busy_seq = None

    def set_safe(self, safe: bool) -> None:
        """Report whether the plant is in the end-of-episode safe state."""
        self._set["safe"](safe)


def check_handshake_layout(image: ProcessImage, db: int, prefix: str = "rl") -> None:
    """Refuse a tag table whose handshake tags are not at the documented addresses."""
    problems = []
    for want in handshake_tags(db, prefix):
        have = image.tags.get(want.name)
        if have is None or (have.key, have.offset, have.bit, have.datatype, have.count) != (
            want.key,
            want.offset,
            want.bit,
            want.datatype,
            want.count,
        ):
            problems.append(
                f"tags: '{want.name}' must be at {want.address}"
                + (f" (found {have.address})" if have else " (missing)")
            )
        elif have.access != want.access or have.trigger != want.trigger:
            problems.append(
                f"tags: '{want.name}' must have access: {want.access}"
                + (f" and trigger: {want.trigger}" if want.trigger else "")
            )
    if problems:
        raise PlcConfigError(f"handshake block DB{db}", problems)
