"""The root exception and its subclasses. Messages are composed from facts."""
from __future__ import annotations

from dataclasses import dataclass


class AmplanError(Exception):
    """Root of every error amplan raises on purpose."""

    exit_code = 1


@dataclass(frozen=True)
class Problem:
    """One validation problem: where, which field, what was expected, what was found."""

    file: str
    line: int | None
    field: str
    expected: str
    found: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else self.file
        field = self.field or "(document)"
        return f"{where}: {field}: expected {self.expected}, found {self.found}"


class InputError(AmplanError, ValueError):
    """Bad input (schema, unreadable file, usage). Exit code 2. Carries every problem found."""

    exit_code = 2

    def __init__(self, problems: list[Problem] | str):
        if isinstance(problems, str):
            self.problems: list[Problem] = []
            super().__init__(problems)
        else:
            self.problems = list(problems)
            super().__init__("\n".join(str(p) for p in self.problems))


class VehicleError(InputError):
    """Invalid vehicle description."""


class MissionError(InputError):
    """Invalid mission file."""


class SingularityError(AmplanError, ArithmeticError):
    """The flatness map is singular (free fall, tilt ≥ π/2) at some sample."""

    def __init__(self, what: str, t: float | None, detail: str):
        self.what, self.t, self.detail = what, t, detail
        at = f" at t = {t:.4f} s" if t is not None else ""
        super().__init__(f"flatness map singular{at}: {what} ({detail})")


class InfeasibleError(AmplanError):
    """A segment cannot be planned. Names the waypoint and the binding constraint."""

    exit_code = 1

    def __init__(self, waypoint: str, constraint: str, detail: str):
        self.waypoint, self.constraint, self.detail = waypoint, constraint, detail
        super().__init__(f"waypoint '{waypoint}': infeasible ({constraint}): {detail}")


class ExportError(AmplanError):
    """A plan cannot be written to, or read back from, an MCAP file. Names the file.

    Exit code 2: the usual cause seen by a user is an unreadable or corrupted plan.mcap given to
    `amplan inspect` / `amplan verify` (bad input); a plan rejected before writing (NaN, shapes)
    carries the same class with the offending field and sample in `detail`.
    """

    exit_code = 2

    def __init__(self, path: str, detail: str):
        self.path, self.detail = str(path), detail
        super().__init__(f"{self.path}: {detail}")


class PlantError(AmplanError, RuntimeError):
    """The plant FMU could not be generated, compiled, loaded or simulated."""
