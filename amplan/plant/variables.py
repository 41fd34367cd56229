"""The plant FMU's variables: names, value references, causality, units, start values.

Naming is Modelica-style (`variableNamingConvention="structured"`, 1-based indices):

===========================  ==========  ==========================================  =========
name                         causality   meaning                                     unit
===========================  ==========  ==========================================  =========
base_position[1..3]          output      base-frame origin p_eb in E (state)         m
base_quaternion[1..4]        output      R_eb as (x, y, z, w) (state)                1
base_velocity[1..3]          output      ṗ_eb in E (state)                           m/s
body_rate[1..3]              output      ω_b in B (state)                            rad/s
joint_position[1..k]         output      η (state)                                   rad | m
joint_velocity[1..k]         output      η̇ (state)                                   rad/s | m/s
rotor_thrust[1..2n]          output      actual thrust after the lag (state)         N
rotor_thrust_cmd[1..2n]      input       commanded thrust (saturated to [0, f_max])  N
joint_effort[1..k]           input       joint torque / force                        N.m | N
base.mass, base.com[i], …    parameter   rigid-body parameters (see dynamics.py)     kg, m, kg.m2
link[j].mass, …              parameter   link j's parameters, in its joint frame     kg, m, kg.m2
moment_ratio                 parameter   yaw reaction torque per newton              m
rotor_time_constant          parameter   first-order thrust lag (0 = none)           s
rotor_max_thrust[1..2n]      parameter   saturation f_max                            N
rk4_max_step                 parameter   largest RK4 sub-step inside fmi2DoStep      s
base_acceleration[1..3]      output      p̈_eb in E (calculated)                      m/s2
body_angular_acceleration[]  output      ω̇_b in B (calculated)                       rad/s2
joint_acceleration[1..k]     output      η̈ (calculated)                              rad/s2 | m/s2
tool_position[1..3]          output      tool origin in E (calculated)               m
tool_quaternion[1..4]        output      R_et as (x, y, z, w), w ≥ 0 (calculated)    1
kinetic_energy               output      T (calculated)                              J
potential_energy             output      V = Σ m g z (calculated)                    J
===========================  ==========  ==========================================  =========

The states are outputs with `initial="exact"`: their start values are the initial state, to be
set (fmi2SetReal) before fmi2ExitInitializationMode. The value reference of a variable is its
position in this table (0-based, in the order above); the C wrapper stores every variable at
index = value reference of one double array.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..text import c_string_literal
from ..vehicle.types import VehicleDescription
from .dynamics import PlantFunctions, default_joint_positions, hover_start

#: FMI unit name → (SI base-unit exponents, display units {name: (factor, offset)}).
UNITS: dict[str, tuple[dict[str, int], dict[str, float]]] = {
    "1": ({}, {}),
    "m": ({"m": 1}, {}),
    "m/s": ({"m": 1, "s": -1}, {}),
    "m/s2": ({"m": 1, "s": -2}, {}),
    "rad": ({"rad": 1}, {"deg": 57.29577951308232}),
    "rad/s": ({"rad": 1, "s": -1}, {"deg/s": 57.29577951308232}),
    "rad/s2": ({"rad": 1, "s": -2}, {"deg/s2": 57.29577951308232}),
    "N": ({"kg": 1, "m": 1, "s": -2}, {}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, {}),
    "J": ({"kg": 1, "m": 2, "s": -2}, {}),
    "kg": ({"kg": 1}, {}),
    "kg.m2": ({"kg": 1, "m": 2}, {}),
    "s": ({"s": 1}, {}),
}

STATE, INPUT, PARAM, CALC = 0, 1, 2, 3
_ROLE = {STATE: ("output", "continuous", "exact"), INPUT: ("input", "continuous", None),
         PARAM: ("parameter", "fixed", "exact"), CALC: ("output", "continuous", "calculated")}


@dataclass(frozen=True)
class Variable:
    """One scalar variable. `kind` is STATE, INPUT, PARAM or CALC (sets causality and friends)."""

    name: str
    vr: int
    kind: int
    unit: str
    start: float | None
    description: str
    min: float | None = None
    max: float | None = None

    @property
    def causality(self) -> str:
        return _ROLE[self.kind][0]

    @property
    def variability(self) -> str:
        return _ROLE[self.kind][1]

    @property
    def initial(self) -> str | None:
        return _ROLE[self.kind][2]


@dataclass(frozen=True, eq=False)
class VariableTable:
    """All variables in value-reference order, plus the block offsets the C wrapper uses."""

    variables: tuple[Variable, ...]
    offsets: dict[str, int]

    def __getitem__(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    @property
    def units(self) -> list[str]:
        seen: list[str] = []
        for v in self.variables:
            if v.unit not in seen:
                seen.append(v.unit)
        return seen


def joint_units(kind: str) -> tuple[str, str, str, str]:
    """(position, velocity, acceleration, effort) units of a 'revolute' or 'prismatic' joint."""
    return ("rad", "rad/s", "rad/s2", "N.m") if kind == "revolute" else ("m", "m/s", "m/s2", "N")


class _Builder:
    """Appends variables in value-reference order and records the block offsets."""

    def __init__(self):
        self.out: list[Variable] = []
        self.offsets: dict[str, int] = {}

    def add(self, block, name, kind, unit, start, descr, lo=None, hi=None) -> None:
        if block is not None:
            self.offsets[block] = len(self.out)
        self.out.append(Variable(name, len(self.out), kind, unit,
                                 None if start is None else float(start), descr, lo, hi))


_XYZ = "xyz"


def _rotor_labels(desc: VehicleDescription) -> list[str]:
    spin_name = {1: "CCW", -1: "CW"}
    return [f"rotor {i + 1} ({spin_name[r.spin]} at "
            f"[{', '.join(f'{c:.4g}' for c in r.position)}] m in B)"
            for i, r in enumerate(desc.rotors)]


def _states(b: _Builder, desc: VehicleDescription, x0, f0, labels) -> None:
    k = desc.k
    for i in range(3):
        b.add("X" if i == 0 else None, f"base_position[{i + 1}]", STATE, "m", x0[i],
              f"base-frame origin, {_XYZ[i]} in the world frame (ENU)")
    for i, c in enumerate("xyzw"):
        b.add(None, f"base_quaternion[{i + 1}]", STATE, "1", x0[3 + i],
              f"base attitude R_eb, quaternion {c} component (x, y, z, w order)", -1.0, 1.0)
    for i in range(3):
        b.add(None, f"base_velocity[{i + 1}]", STATE, "m/s", x0[7 + i],
              f"base-frame origin velocity, {_XYZ[i]} in the world frame")
    for i in range(3):
        b.add(None, f"body_rate[{i + 1}]", STATE, "rad/s", x0[10 + i],
              f"base angular velocity about the body {_XYZ[i]} axis (FLU)")
    for j, jt in enumerate(desc.joints):
        u = joint_units(jt.kind)
        b.add(None, f"joint_position[{j + 1}]", STATE, u[0], x0[13 + j],
              f"joint '{jt.name}' ({jt.kind}) position; limits [{jt.lower:g}, {jt.upper:g}] "
              f"{u[0]} are not enforced by the plant")
    for j, jt in enumerate(desc.joints):
        b.add(None, f"joint_velocity[{j + 1}]", STATE, joint_units(jt.kind)[1], x0[13 + k + j],
              f"joint '{jt.name}' ({jt.kind}) velocity")
    for i in range(desc.n_rotors):
        b.add("F" if i == 0 else None, f"rotor_thrust[{i + 1}]", STATE, "N", f0[i],
              f"{labels[i]}: actual thrust along +z_b after the first-order lag", 0.0)


def _inputs(b: _Builder, desc: VehicleDescription, f0, tau0, labels) -> None:
    for i in range(desc.n_rotors):
        b.add("CMD" if i == 0 else None, f"rotor_thrust_cmd[{i + 1}]", INPUT, "N", f0[i],
              f"{labels[i]}: commanded thrust, saturated to [0, rotor_max_thrust]")
    b.offsets["TAU"] = len(b.out)
    for j, jt in enumerate(desc.joints):
        u = joint_units(jt.kind)
        b.add(None, f"joint_effort[{j + 1}]", INPUT, u[3], tau0[j],
              f"joint '{jt.name}' {'torque' if jt.kind == 'revolute' else 'force'} "
              f"(rating {jt.effort:g} {u[3]}, not enforced)")


def _parameters(b: _Builder, desc: VehicleDescription, fns: PlantFunctions, labels) -> None:
    b.offsets["P"] = len(b.out)
    for p in fns.parameters:
        lo = 0.0 if p.name.endswith(".mass") else None
        b.add(None, p.name, PARAM, p.unit, p.default, p.description, lo)
    b.add("TAU_LAG", "rotor_time_constant", PARAM, "s", desc.rotor_time_constant,
          "first-order rotor thrust lag time constant (0 = no lag)", 0.0)
    for i, r in enumerate(desc.rotors):
        b.add("FMAX" if i == 0 else None, f"rotor_max_thrust[{i + 1}]", PARAM, "N", r.max_thrust,
              f"{labels[i]}: maximum thrust", 0.0)
    b.add("HMAX", "rk4_max_step", PARAM, "s", 1e-3,
          "largest fixed RK4 sub-step inside one fmi2DoStep", 0.0)


def _calculated(b: _Builder, desc: VehicleDescription) -> None:
    for i in range(3):
        b.add("ACC" if i == 0 else None, f"base_acceleration[{i + 1}]", CALC, "m/s2", None,
              f"base-frame origin acceleration, {_XYZ[i]} in the world frame")
    for i in range(3):
        b.add(None, f"body_angular_acceleration[{i + 1}]", CALC, "rad/s2", None,
              f"time derivative of body_rate[{i + 1}]")
    for j, jt in enumerate(desc.joints):
        b.add(None, f"joint_acceleration[{j + 1}]", CALC, joint_units(jt.kind)[2], None,
              f"joint '{jt.name}' acceleration")
    for i in range(3):
        b.add("TOOL_P" if i == 0 else None, f"tool_position[{i + 1}]", CALC, "m", None,
              f"tool '{desc.tool.name}' frame origin, {_XYZ[i]} in the world frame")
    for i, c in enumerate("xyzw"):
        b.add("TOOL_Q" if i == 0 else None, f"tool_quaternion[{i + 1}]", CALC, "1", None,
              f"tool attitude R_et, quaternion {c} component (w >= 0)", -1.0, 1.0)
    b.add("KE", "kinetic_energy", CALC, "J", None, "kinetic energy of all bodies")
    b.add("PE", "potential_energy", CALC, "J", None, "gravitational potential energy (z = 0 datum)")


def plant_variables(desc: VehicleDescription, fns: PlantFunctions) -> VariableTable:
    """Build the variable table of `desc` (start values: level hover at the origin, η = 0
    clipped to the limits, rotors and joint efforts at the hover values of the plant model)."""
    x0, f0, tau0 = hover_start(fns, default_joint_positions(desc))
    labels = _rotor_labels(desc)
    b = _Builder()
    _states(b, desc, x0, f0, labels)
    _inputs(b, desc, f0, tau0, labels)
    _parameters(b, desc, fns, labels)
    _calculated(b, desc)
    b.offsets["NV"] = len(b.out)
    return VariableTable(tuple(b.out), b.offsets)


def c_layout_header(table: VariableTable, guid: str, model_name: str, k: int, nr: int,
                    nx: int, n_params: int) -> str:
    """The `amplan_layout.h` header of the C wrapper (offsets, start values, kinds, names).

    Every string reaches C through `c_string_literal` (a real encoder), whatever its source."""
    o = table.offsets
    lines = ["/* Generated by amplan.plant.variables: variable layout of this FMU. */",
             "#ifndef AMPLAN_LAYOUT_H", "#define AMPLAN_LAYOUT_H",
             f"#define AMP_GUID {c_string_literal(guid)}",
             f"#define AMP_MODEL_NAME {c_string_literal(model_name)}",
             f"#define AMP_K {k}", f"#define AMP_NR {nr}", f"#define AMP_NX {nx}",
             f"#define AMP_NP {n_params}"]
    for key in ("X", "F", "CMD", "TAU", "P", "TAU_LAG", "FMAX", "HMAX", "ACC", "TOOL_P",
                "TOOL_Q", "KE", "PE"):
        lines.append(f"#define VR_{key} {o[key]}")
    lines.append(f"#define AMP_NV {o['NV']}")
    starts = ", ".join(repr(0.0 if v.start is None else float(v.start)) for v in table.variables)
    kinds = ", ".join(str(v.kind) for v in table.variables)
    names = ", ".join(c_string_literal(v.name) for v in table.variables)
    lines += [f"static const double amp_start[AMP_NV] = {{{starts}}};",
              f"static const unsigned char amp_kind[AMP_NV] = {{{kinds}}};",
              f"static const char *const amp_names[AMP_NV] = {{{names}}};",
              "#endif", ""]
    assert o["X"] == 0 and o["F"] == nx and o["NV"] == len(table.variables)
    assert np.all([v.vr == i for i, v in enumerate(table.variables)])
    return "\n".join(lines)
