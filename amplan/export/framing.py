"""How plan.mcap frames the mission in time for PX4 offboard: a lead-in and a tail.

PX4 accepts the switch to Offboard only while the offboard heartbeat is already streaming, and
triggers its offboard-loss failsafe COM_OF_LOSS_T (default 1 s) after the last one. So the file
does not start with the first move nor end with the mission:

- lead-in: `n_lead = ceil(lead_in_s · rate)` samples before the mission, at mission times
  −n_lead/rate … −1/rate, hovering at the start pose (the plan's first sample with every
  derivative zero: velocity, acceleration, jerk, body rates and accelerations, joint rates);
- the plan's own samples (mission time t ≥ 0, as in summary.json);
- tail: samples after the plan's last one, on the same grid, holding the final pose (its last
  sample, derivatives zero), until at least `tail_s` after the mission end t_end. Hence the
  final hold is sampled to its end even with tail_s = 0 (the plan's grid stops up to one period
  before t_end).

Every sample keeps its mission time t; the file's first message is at the start time, the
mission starts `n_lead / rate` later (metadata `mission_start_ns`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..plan.types import SampledPlan

LEAD_IN, TAIL = "lead_in", "tail"


@dataclass(frozen=True, eq=False)
class Framing:
    """The file's M samples: t (M,) mission time (s); index (M,) the plan sample each shows;
    phase (M,) 'lead_in' | 'move' | 'hold' | 'tail'; n_lead, n_tail extra samples; t_end the
    mission end (s); rate_hz."""

    t: np.ndarray
    index: np.ndarray
    phase: np.ndarray
    n_lead: int
    n_tail: int
    t_end: float
    rate_hz: float

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @property
    def in_mission(self) -> np.ndarray:
        """(M,) bool: the plan's own samples."""
        return ~np.isin(self.phase, (LEAD_IN, TAIL))

    @property
    def lead_in_s(self) -> float:
        """Lead-in actually written (s): whole setpoint periods."""
        return self.n_lead / self.rate_hz

    @property
    def tail_s(self) -> float:
        """Time from the mission end to the last sample (s)."""
        return max(float(self.t[-1]) - self.t_end, 0.0)

    @property
    def offset_ns(self) -> int:
        """Mission start relative to the file's first message (ns)."""
        return int(np.rint(self.n_lead / self.rate_hz * 1e9))

    def stamps_ns(self, start_time_ns: int) -> np.ndarray:
        """(M,) int64 log time of each sample: start + offset + round(t · 1e9)."""
        return int(start_time_ns) + self.offset_ns + np.rint(self.t * 1e9).astype(np.int64)

    def hold(self, x) -> np.ndarray:
        """A per-sample plan array (N, ...) on the file's samples: the start/final values held."""
        return np.asarray(x)[self.index]

    def rest(self, x) -> np.ndarray:
        """A per-sample derivative (N, ...) on the file's samples: zero in lead-in and tail."""
        a = np.array(np.asarray(x, dtype=float)[self.index])
        a[~self.in_mission] = 0.0
        return a


def frame_plan(plan: SampledPlan, lead_in_s: float, tail_s: float) -> Framing:
    """The lead-in and tail of `plan` (module docstring). lead_in_s, tail_s ≥ 0 (s)."""
    t = np.asarray(plan.t, float)
    N, rate = t.shape[0], float(plan.rate_hz)
    t_end = max([float(s.t_end) for s in plan.segments] + [float(t[-1])])
    n_lead = int(math.ceil(lead_in_s * rate - 1e-9)) if lead_in_s > 0 else 0
    span = t_end + tail_s - float(t[-1])
    n_tail = int(math.ceil(span * rate - 1e-9)) if span > 1e-9 else 0
    moving = np.asarray(plan.moving, bool)
    phase = np.concatenate([np.full(n_lead, LEAD_IN, dtype=object),
                            np.where(moving, "move", "hold").astype(object),
                            np.full(n_tail, TAIL, dtype=object)])
    times = np.concatenate([np.arange(-n_lead, 0) / rate, t,
                            float(t[-1]) + np.arange(1, n_tail + 1) / rate])
    index = np.concatenate([np.zeros(n_lead, int), np.arange(N), np.full(n_tail, N - 1)])
    return Framing(times, index, phase, n_lead, n_tail, t_end, rate)
