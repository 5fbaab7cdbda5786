"""Errors of the soft-PLC (STYLE.md rule 5): one class, messages that say what to do next."""

from __future__ import annotations


class PlcError(Exception):
    """The soft-PLC refused a configuration, an address or a request.

    ``PlcError`` does not derive from ``cosim.CosimError`` because ``plc_emulator``
    imports nothing of ``cosim``; the PLC participant turns it into a ``ParticipantError``.
    """


class PlcConfigError(PlcError):
    """A PLC YAML file (tag table, program, cycle) is invalid; lists every problem found."""

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = list(problems)
        lines = "\n".join(f"  {source}: {p}" for p in self.problems)
        super().__init__(f"{len(self.problems)} problem(s) in the PLC configuration:\n{lines}")
