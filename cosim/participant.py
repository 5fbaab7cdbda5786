"""The participant contract: everything the master knows about a co-simulation unit.

An FMU, a soft-PLC client, an RL agent and a plain Python callable implement the
same calls; a remote participant (over zenoh) is one more implementation of them.
See DESIGN.md, "The participant interface".
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

Value = float | int | bool | str | list[float]  # a list: the values of an array variable, row-major
Causality = Literal["input", "output", "parameter"]
VarType = Literal["Real", "Integer", "Boolean", "String"]


@dataclass(frozen=True)
class Variable:
    """A variable a participant exposes to the master."""

    name: str
    causality: Causality
    type: VarType = "Real"
    unit: str | None = None
    start: Value | None = None
    description: str = ""
    required: bool = False
    """An input the participant cannot run without (validation warns when unconnected)."""
    shape: tuple[int, ...] = ()
    """Dimensions of an array variable (FMI 3.0), ``()`` for a scalar; its value is a flat list."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "shape", tuple(int(n) for n in self.shape))  # lists arrive over msgpack

    @property
    def size(self) -> int:
        """Number of values: the product of the dimensions, 1 for a scalar."""
        return math.prod(self.shape)


class Participant(ABC):
    """A co-simulation unit stepped by the master at the communication step.

    The master calls, in this order: ``variables`` (any time), ``setup`` once,
    then per communication step ``set_inputs``, ``start_step``/``finish_step``
    (or ``step``), ``get_outputs``; finally ``terminate``.
    """

    name: str

    @abstractmethod
    def variables(self) -> list[Variable]:
        """Every input, output and parameter, with causality, type, unit and start."""

    @abstractmethod
    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        """Instantiate and initialise at ``start_time`` with parameters and start values."""

    @abstractmethod
    def set_inputs(self, values: Mapping[str, Value]) -> None:
        """Set input values for the next step."""

    @abstractmethod
    def step(self, t: float, dt: float) -> None:
        """Advance from ``t`` to ``t + dt``."""

    @abstractmethod
    def get_outputs(self) -> dict[str, Value]:
        """Output values at the current time."""

    def start_step(self, t: float, dt: float) -> None:
        """Begin a step without waiting for it; a remote participant sends its request here.

        The master starts the steps of all participants of a Jacobi group before it
        finishes any, so remote round trips overlap. The default steps synchronously.
        """
        self.step(t, dt)

    def finish_step(self) -> None:
        """Wait for the step begun by ``start_step``; the default has nothing to wait for."""

    @property
    def direct_feedthrough(self) -> bool:
        """Whether an output at the end of a step depends directly on that step's inputs.

        A plain function does; an FMU's outputs after doStep come from its states and do
        not, unless its model structure says so. Gauss-Seidel loop detection uses it.
        """
        return False

    @property
    def can_save_state(self) -> bool:
        """Whether ``save_state``/``load_state`` are supported."""
        return False

    def save_state(self) -> bytes:
        """Serialise the complete state (FMI get/serialize FMU state, a DEM checkpoint)."""
        raise NotImplementedError(f"participant '{self.name}' cannot save its state")

    def load_state(self, state: bytes) -> None:
        """Restore a state made by ``save_state``."""
        raise NotImplementedError(f"participant '{self.name}' cannot load a state")

    def terminate(self) -> None:
        """Release every resource; called once, also after a failure."""
