"""PLC programs: Python function blocks over the process image, run by the scan cycle as OB1."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

from plc_emulator.errors import PlcConfigError
from plc_emulator.image import ProcessImage


class Program(ABC):
    """OB100 (``startup``) and OB1 (``cycle``) of a soft-PLC.

    A program reaches the plant only through tags of the process image; it keeps no state
    that a restart should lose outside the image (instance data lives in data blocks).
    """

    required_tags: Sequence[str] = ()
    """Tags the program needs; a missing one is reported at load time with every other."""

    def __init__(self, image: ProcessImage, parameters: Mapping[str, Any], cycle_time_s: float):
        missing = [n for n in self.required_tags if n not in image.tags]
        if missing:
            raise PlcConfigError(type(self).__name__, [f"tags: missing '{n}'" for n in missing])
        self.image = image
        self.parameters = dict(parameters)
        self.cycle_time_s = cycle_time_s

    def startup(self) -> None:
        """OB100: run once at each STOP -> RUN transition, after non-retentive memory is reset."""

    @abstractmethod
    def cycle(self, t_s: float, dt_s: float) -> None:
        """OB1: one scan at PLC time ``t_s``, ``dt_s`` after the previous one."""

    def get_state(self) -> object:
        """State the program keeps outside the image (picklable), for snapshots; None if none."""
        return None

    def set_state(self, state: object) -> None:
        """Restore what ``get_state`` returned."""
