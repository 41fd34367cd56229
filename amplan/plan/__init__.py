"""The plan stage: takes a Mission and its VehicleModel and gives a `PlanResult` (per segment the
unit-time path, its duration T, margins and binding constraint) and a `SampledPlan`.

Steps: `ik` (hover configurations) → `spatial` (Bernstein pieces, `poly`; QP with CVXPY + OSQP)
→ `temporal` (presolve and the exact dilation search on `constraints`, Table I) →
`planner` (strings them together and samples the flatness map); `toppra_bound` is the
independent lower bound, `waypoint_baseline` the Ruckig kinematic baseline.
"""
