"""The presolve's total-thrust interval: Lemma 2's, or, where Lemma 2 cannot apply, the
necessary one (paper §IV.B, eq. 13).

Lemma 2 gives an interval [f̃_min, f̃_max] inside which every body torque of the box
|τ_b| ≤ τ_b^max is realizable with every rotor within its limits (vehicle.model
thrust_bounds_tightened, exact for any rotor count). A trajectory whose thrust stays inside it
meets the rotor, total-thrust and body-torque limits whatever torque it needs: a sufficient
condition, which the presolve turns into a duration (eq. 18).

Every segment starts and ends in hover, at f_t = m_t g. When the interval excludes m_t g (the
torque box is too large for the rotors at hover thrust: lo > m_t g, hi < m_t g, or the interval
is empty), no trajectory satisfies Lemma 2, not even hover; the paper does not say what to do.
amplan then says so (log and summary.json) and the presolve uses only the necessary interval
(0, Σ f_max]: its duration is a first trial, grown until every Table I limit holds at the
samples, as always.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from ..text import fixed
from ..vehicle.model import VehicleModel

log = logging.getLogger(__name__)
_TOLD: set[str] = set()


@dataclass(frozen=True)
class PresolveThrust:
    """lo, hi: the interval the presolve uses (N). lemma2: Lemma 2's (lo > hi: empty).
    hover: m_t g (N). applies: whether Lemma 2's interval holds hover (it is then the one
    used). note: what was done and why, "" when Lemma 2 applies."""

    lo: float
    hi: float
    lemma2: tuple[float, float]
    hover: float
    applies: bool
    note: str

    @property
    def interval(self) -> tuple[float, float]:
        return self.lo, self.hi

    def summary(self) -> dict:
        """summary.json's `lemma2` section."""
        lo, hi = self.lemma2
        fin = [round(x, 4) if math.isfinite(x) else None for x in (lo, hi)]
        return {"interval_N": fin if lo <= hi else None, "hover_thrust_N": round(self.hover, 4),
                "applies": self.applies, "presolve_interval_N": [round(self.lo, 4), round(self.hi, 4)],
                "note": self.note}


def presolve_thrust(vm: VehicleModel) -> PresolveThrust:
    """The presolve's thrust interval for this vehicle (module docstring); logs a warning
    (once per vehicle and process) when Lemma 2 does not apply."""
    lo, hi = vm.thrust_bounds_tightened
    hover = vm.hover_thrust
    if lo <= hover <= hi:
        return PresolveThrust(lo, hi, (lo, hi), hover, True, "")
    total = float(vm.f_max.sum())
    what = (f"Lemma 2's interval [{fixed(lo)}, {fixed(hi)}] N excludes the hover thrust "
            f"{fixed(hover)} N" if lo <= hi else "Lemma 2's interval is empty")
    note = (f"{what}: the body-torque box {[round(float(x), 3) for x in vm.desc.body_torque_max]} "
            f"N·m is not realizable with the rotors at hover thrust, so no segment (each starts "
            f"and ends in hover) can satisfy Lemma 2; the presolve uses the necessary interval "
            f"(0, {fixed(total)}] N instead, and every rotor, thrust and torque limit is checked at "
            f"the samples")
    key = vm.desc.sha256 or vm.desc.name
    if key not in _TOLD:
        _TOLD.add(key)
        log.warning("%s: %s", vm.desc.name, note)
    return PresolveThrust(0.0, total, (lo, hi), hover, False, note)
