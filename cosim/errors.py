"""The error hierarchy of the co-simulation (STYLE.md rule 5).

``CosimError`` is the root; ``ScenarioError`` is raised before t=0 (a bad scenario),
``SimulationError`` during a run, and ``ParticipantError`` names the participant,
the call and the simulation time at which it failed.
"""

from __future__ import annotations

from dataclasses import dataclass


class CosimError(Exception):
    """Root of every error that dem-cosim raises on purpose."""


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a scenario: where it is, what is wrong, how to fix it."""

    file: str
    field: str
    message: str
    severity: str = "error"  # "error" | "warning"

    def __str__(self) -> str:
        tag = "" if self.severity == "error" else f"{self.severity}: "
        return f"{self.file}: {self.field}: {tag}{self.message}"


class ScenarioError(CosimError):
    """A scenario is invalid; carries every problem found, not just the first."""

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        errors = [p for p in self.problems if p.severity == "error"]
        lines = "\n".join(f"  {p}" for p in self.problems)
        super().__init__(f"{len(errors)} problem(s) in the scenario:\n{lines}")


class SimulationError(CosimError):
    """Something went wrong during a run (after t=0)."""


class ParticipantError(SimulationError):
    """A participant's call failed; names participant, call, status and time."""

    def __init__(self, participant: str, call: str, detail: str, time: float | None = None):
        self.participant = participant
        self.call = call
        self.detail = detail
        self.time = time
        at = "" if time is None else f" at t={time:.9g} s"
        super().__init__(f"participant '{participant}': {call} failed{at}: {detail}")
