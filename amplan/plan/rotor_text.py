"""Rotor-thrust limits in words, for the planner's infeasibility messages: which rotor (or
which combination, when no allocation within [0, f_max] gives the wrench: vehicle.allocation)
falls short, and by how much."""
from __future__ import annotations

import numpy as np

from ..vehicle.model import VehicleModel


def rotor_shortfall(vm: VehicleModel, label: str, margin: float, where: str = "",
                    w: np.ndarray | None = None, num=lambda x: f"{x:.3g}") -> str:
    """A rotor-thrust margin < 0 in words. A single rotor's facet (always, on a quadrotor): what
    that rotor would need ("rotor 3 needs 21.6 N, allowed [0, 18] N"); else the rotors that no
    allocation keeps within their limits, by how much (in units of f_max), and, given the
    wrench w, the thrust the minimum-norm allocation would ask of its most loaded rotor. num:
    how a thrust is written."""
    from ..text import fixed

    over = -margin
    if label.startswith("rotor "):
        i = int(label.split()[1]) - 1
        F = vm.f_max[i]
        f = -over * F if label.endswith("min") else F * (1 + over)
        return f"rotor {i + 1} needs {num(f)} N{where}, allowed [0, {num(F)}] N"
    text = (f"no allocation keeps the rotors within [0, f_max]{where}: "
            f"{label[len('rotors '):]} short by {over:.3g}·f_max")
    if w is not None:
        f = vm.allocation_pinv @ np.asarray(w, float)
        i = int(np.argmax(np.maximum(f - vm.f_max, -f)))
        text += (f" (the minimum-norm allocation: rotor {i + 1} needs {fixed(f[i])} N, allowed "
                 f"[0, {fixed(vm.f_max[i])}] N)")
    return text


def hover_rotor_problem(vm: VehicleModel, f_t: float, tau_b: np.ndarray, where: str) -> str | None:
    """None when some allocation within [0, f_max] gives the hover wrench [f_t, τ_b], else the
    problem in words (`rotor_shortfall`)."""
    m = vm.alloc.margin_table(np.r_[f_t, tau_b][None])[0]
    j = int(np.argmin(m))
    if m[j] >= -1e-9:
        return None
    from ..text import fixed

    return rotor_shortfall(vm, vm.alloc.labels[j], float(m[j]), " " + where,
                           np.r_[f_t, tau_b], fixed)
