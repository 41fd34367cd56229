"""Typed results of `amplan verify` (closed-loop co-simulation of a plan.mcap with the plant FMU)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import AmplanError


class VerifyError(AmplanError, RuntimeError):
    """The co-simulation could not run (bad plan file, plant failure) or the file's setpoints
    are not the plan (setpoints.SetpointError). Exit code 1."""


@dataclass(frozen=True, eq=False)
class Tracking:
    """Tracking errors over time (actual − planned), world frame, m.

    Every sample of the flown file: lead-in, mission, tail. t (N,) s mission time (< 0 in the
    lead-in); base_error, tool_error (N, 3); segment (N,) int; rotor_saturated (N,) bool;
    in_mission (N,) bool: the plan's own samples (None: all).
    """

    t: np.ndarray
    base_error: np.ndarray
    tool_error: np.ndarray
    segment: np.ndarray
    rotor_saturated: np.ndarray
    in_mission: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class VerifyOutcome:
    """passed, the verify.json content (schema amplan.verify/1) and the tracking time series."""

    passed: bool
    report: dict
    tracking: Tracking | None = None
    message: str = ""
    extra: dict = field(default_factory=dict)
