"""What `amplan verify` flies: the setpoints PX4 is sent, read back from plan.mcap and checked.

The emulated flight stack takes the base setpoints from `/fmu/in/trajectory_setpoint` (NED,
float32, converted back to ENU: (x, y, z) → (y, x, −z), ψ = π/2 − yaw_ned), the joint setpoints
from `/amplan/joint_setpoint`, and with full feedforward the attitude, body rates, thrust and
torques from `/amplan/base_pose`, `/amplan/base_twist` and `/amplan/feedforward` (PX4 is not sent
those). Before flying, every value of the file must be finite (the PX4 jerk may be NaN: "not
controlled", what amplan writes, issue 16), and the PX4 setpoints must agree
with the plan's own copies on `/amplan/*`:

- position, velocity, acceleration with base_pose, base_twist, base_accel; yaw with the yaw of
  base_pose's orientation; yawspeed with −(world angular velocity)_z of base_twist, within
  float32 rounding: |px4 − copy| ≤ 2⁻²⁴·|copy| (round to nearest; the unit roundoff of float32)
  + 1e-12 (float64 recomputation of the yaw from the quaternion);
- the OffboardControlMode heartbeat asks for position, velocity and acceleration control, and
  nothing else, at every sample;
- the PX4 `timestamp` fields hold what the metadata says (0, or the header stamp in µs).

A missing or extra sample on any topic is found by the reader (InconsistentPlanError). Any
problem: SetpointError (exit code 1) naming topic, field, time and how many samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..export import ros
from ..rotations import quat_to_matrix, wrap_pi
from .types import VerifyError

FLOAT32_ROUNDOFF = 2.0 ** -24
ABS_TOL = 1e-12


class SetpointError(VerifyError):
    """The file would send PX4 something other than the plan, or values that are not finite."""

    exit_code = 1

    def __init__(self, path: str, problems: list[str]):
        self.problems = list(problems)
        super().__init__(f"{path}: the setpoints PX4 is sent are not the plan:\n"
                         + "\n".join(f"  - {p}" for p in self.problems))


@dataclass(frozen=True, eq=False)
class Setpoints:
    """Per file sample (N,): what the flight stack is given. ENU, SI.

    position, velocity, acceleration (N, 3) and yaw (N,) from the PX4 setpoint; joint_position,
    joint_velocity (N, k) and joint_effort (N, k) or None from /amplan/joint_setpoint; thrust (N,),
    torque (N, 3), attitude (N, 3, 3) and body_rates (N, 3) the feedforward topics (None
    without feedforward). flown: the topics read.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: np.ndarray
    joint_position: np.ndarray
    joint_velocity: np.ndarray
    joint_effort: np.ndarray | None
    thrust: np.ndarray | None
    torque: np.ndarray | None
    attitude: np.ndarray
    body_rates: np.ndarray
    flown: tuple[str, ...]


def flown_setpoints(rec) -> Setpoints:
    """The setpoints of PlanRecording `rec`; SetpointError when any check fails (docstring)."""
    problems = _non_finite(rec)
    if not problems:
        problems = _disagreements(rec) + _heartbeat(rec) + _timestamps(rec)
    if problems:
        raise SetpointError(rec.path, problems)
    f8 = np.float64
    ff = rec.has_feedforward
    return Setpoints(
        t=rec.t, position=ros.ned_to_enu(rec.px4_position.astype(f8)),
        velocity=ros.ned_to_enu(rec.px4_velocity.astype(f8)),
        acceleration=ros.ned_to_enu(rec.px4_acceleration.astype(f8)),
        yaw=wrap_pi(np.pi / 2 - rec.px4_yaw.astype(f8)),
        joint_position=rec.joint_position, joint_velocity=rec.joint_velocity,
        joint_effort=rec.joint_effort, thrust=rec.thrust, torque=rec.torque,
        attitude=quat_to_matrix(rec.base_quat), body_rates=rec.body_rates,
        flown=(ros.TRAJECTORY_SETPOINT, ros.OFFBOARD_CONTROL_MODE, ros.JOINT_SETPOINT)
        + ((ros.BASE_POSE, ros.BASE_TWIST, ros.FEEDFORWARD) if ff else ()))


def _at(rec, i: int) -> str:
    return f"t = {float(rec.t[i]):.3f} s (sample {i}, phase {rec.phase[i]})"


def _fields(rec) -> list[tuple[str, np.ndarray | None]]:
    ts, pose, tw, ac = ros.TRAJECTORY_SETPOINT, ros.BASE_POSE, ros.BASE_TWIST, ros.BASE_ACCEL
    js, ff, tool = ros.JOINT_SETPOINT, ros.FEEDFORWARD, ros.TOOL_POSE
    return [(f"{ts}.position", rec.px4_position), (f"{ts}.velocity", rec.px4_velocity),
            (f"{ts}.acceleration", rec.px4_acceleration), (f"{ts}.jerk", rec.px4_jerk),
            (f"{ts}.yaw", rec.px4_yaw), (f"{ts}.yawspeed", rec.px4_yawspeed),
            (f"{pose}.pose.position", rec.base_position),
            (f"{pose}.pose.orientation", rec.base_quat),
            (f"{tw}.twist.linear", rec.base_velocity),
            (f"{tw}.twist.angular", rec.base_angular_velocity),
            (f"{ac}.accel.linear", rec.base_acceleration),
            (f"{ac}.accel.angular", rec.base_angular_acceleration),
            (f"{js}.position", rec.joint_position), (f"{js}.velocity", rec.joint_velocity),
            (f"{js}.effort", rec.joint_effort), (f"{ff}.wrench.force.z", rec.thrust),
            (f"{ff}.wrench.torque", rec.torque), (f"{ros.ROTOR_THRUST}.data", rec.rotor_thrust),
            (f"{tool}.pose.position", rec.tool_position),
            (f"{tool}.pose.orientation", rec.tool_quat)]


def _non_finite(rec) -> list[str]:
    """Every value finite; the PX4 jerk may be NaN as a whole sample ("not controlled", what
    amplan writes)."""
    out = []
    jerk = f"{ros.TRAJECTORY_SETPOINT}.jerk"
    for name, a in _fields(rec):
        if a is None:
            continue
        a = np.asarray(a, dtype=float).reshape(rec.n_samples, -1)
        bad = ~np.isfinite(a)
        if name == jerk:
            bad &= ~np.all(np.isnan(a), axis=1, keepdims=True)
        if bad.any():
            i, j = (int(x) for x in np.argwhere(bad)[0])
            col = f"[{j}]" if a.shape[1] > 1 else ""
            out.append(f"{name}{col}: {a[i, j]} at {_at(rec, i)}; "
                       f"{int(bad.any(axis=1).sum())} of {rec.n_samples} samples not finite")
    return out


def _differ(rec, name: str, flown: np.ndarray, copy_name: str, copy: np.ndarray,
            wrap: bool = False) -> list[str]:
    """flown (N, c) against copy (N, c) within float32 rounding; one problem per column."""
    flown = np.asarray(flown, dtype=float).reshape(rec.n_samples, -1)
    copy = np.asarray(copy, dtype=float).reshape(rec.n_samples, -1)
    d = flown - copy
    if wrap:
        d = wrap_pi(d)
    bad = np.abs(d) > FLOAT32_ROUNDOFF * np.abs(copy) + ABS_TOL
    out = []
    for j in np.flatnonzero(bad.any(axis=0)):
        i = int(np.argmax(bad[:, j]))
        col = f"[{j}]" if flown.shape[1] > 1 else ""
        out.append(f"{name}{col} = {flown[i, j]:.9g} but {copy_name}{col} gives "
                   f"{copy[i, j]:.9g} at {_at(rec, i)}; {int(bad[:, j].sum())} samples differ")
    return out


def _disagreements(rec) -> list[str]:
    ts = ros.TRAJECTORY_SETPOINT
    R = quat_to_matrix(rec.base_quat)
    psi = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    ned = ros.enu_to_ned
    return [*_differ(rec, f"{ts}.position", rec.px4_position,
                     f"{ros.BASE_POSE}.pose.position (in NED)", ned(rec.base_position)),
            *_differ(rec, f"{ts}.velocity", rec.px4_velocity,
                     f"{ros.BASE_TWIST}.twist.linear (in NED)", ned(rec.base_velocity)),
            *_differ(rec, f"{ts}.acceleration", rec.px4_acceleration,
                     f"{ros.BASE_ACCEL}.accel.linear (in NED)", ned(rec.base_acceleration)),
            *_differ(rec, f"{ts}.yaw", rec.px4_yaw,
                     f"{ros.BASE_POSE}.pose.orientation (π/2 − yaw)", ros.yaw_enu_to_ned(psi),
                     wrap=True),
            *_differ(rec, f"{ts}.yawspeed", rec.px4_yawspeed,
                     f"{ros.BASE_TWIST}.twist.angular.z (negated)",
                     -rec.base_angular_velocity[:, 2])]


def _heartbeat(rec) -> list[str]:
    out = []
    flags = rec.px4_offboard
    for name, want in (("position", True), ("velocity", True), ("acceleration", True),
                       ("attitude", False), ("body_rate", False), ("thrust_and_torque", False),
                       ("direct_actuator", False), ("actuator", False)):
        v = flags.get(name)
        if v is None:
            if want:
                out.append(f"{ros.OFFBOARD_CONTROL_MODE}.{name}: missing from the definition")
            continue
        bad = np.asarray(v, bool) != want
        if bad.any():
            i = int(np.argmax(bad))
            out.append(f"{ros.OFFBOARD_CONTROL_MODE}.{name}: {str(not want).lower()} at "
                       f"{_at(rec, i)}; expected {str(want).lower()} ({int(bad.sum())} samples)")
    return out


def _timestamps(rec) -> list[str]:
    mode = rec.metadata.get("px4_timestamp", "stamp")   # files before format 2: the stamp
    want = np.zeros(rec.n_samples, np.int64) if mode == "zero" else rec.stamp_ns // 1000
    out = []
    for topic, ts in ((ros.TRAJECTORY_SETPOINT, rec.px4_timestamp_us),
                      (ros.OFFBOARD_CONTROL_MODE, rec.px4_offboard.get("timestamp"))):
        if ts is None:
            continue
        bad = np.asarray(ts, np.int64) != want
        if bad.any():
            i = int(np.argmax(bad))
            out.append(f"{topic}.timestamp = {int(ts[i])} µs at {_at(rec, i)}; expected "
                       f"{int(want[i])} (px4_timestamp: {mode}; {int(bad.sum())} samples)")
    return out
