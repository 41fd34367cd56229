"""Typed results of `amplan verify` (closed-loop co-simulation of a plan.mcap with the plant FMU)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Tracking:
    """Tracking errors over time (actual − planned), world frame, m.

    t (N,) s; base_error, tool_error (N, 3); segment (N,) int; rotor_saturated (N,) bool.
    """

    t: np.ndarray
    base_error: np.ndarray
    tool_error: np.ndarray
    segment: np.ndarray
    rotor_saturated: np.ndarray


@dataclass(frozen=True, eq=False)
class VerifyOutcome:
    """passed, the verify.json content (schema amplan.verify/1) and the tracking time series."""

    passed: bool
    report: dict
    tracking: Tracking | None = None
    message: str = ""
    extra: dict = field(default_factory=dict)
