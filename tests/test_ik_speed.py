"""The fast path of the hover IK (amplan.plan.ik._root_fast, _closest_newton) against SciPy's path.

ik.solve first tries an unbounded trust-region Gauss–Newton and a Newton method on the KKT
conditions of the redundancy resolution, and falls back to SciPy's bounded TRF and SLSQP (the
reference implementation) when a joint limit becomes active or the fast path does not converge.
These tests check the pieces (derivatives, caching) and that both paths give the same answers.
No timings here: see benchmarks/.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from amplan.plan import ik
from amplan.errors import InfeasibleError
from conftest import model

ROOT_PLANTS = ["quad_boom", "quad_1dof", "am4dof_camera", "am3dof_gripper"]


SYNTH4 = """name: synth_k4
description: quadrotor with a pitch/roll/pitch/roll arm
base: {mass: 2.7, inertia: [0.030, 0.030, 0.052], com: [-0.02, 0.0, 0.0]}
rotors: {layout: x, count: 4, arm_length: 0.25, max_thrust: 18.0, moment_ratio: 0.016,
          time_constant: 0.03}
body_torque_max: [1.5, 1.5, 0.15]
arm:
  joints:
""" + "".join(f"""    - name: j{j}
      type: revolute
      axis: {[0, 1, 0] if j % 2 == 0 else [1, 0, 0]}
      origin: {{xyz: {[0.05, 0.0, -0.08] if j == 0 else [0.08, 0.0, 0.0]}}}
      limits: {{lower: -1.2, upper: 1.2, velocity: 3.0, effort: 8.0}}
      link: {{mass: 0.08, com: [0.04, 0, 0], inertia: [2.0e-5, 6.0e-5, 6.0e-5]}}
""" for j in range(4)) + """tool: {name: camera, kind: camera, parent: j3,
       origin: {xyz: [0.05, 0.0, 0.0]}}
d_am: [0.5, 0.5, 0.3]
"""


@pytest.fixture(scope="module")
def synth4(tmp_path_factory):
    """A 4-joint pitch/roll/pitch/roll arm: its solution manifolds are curved (unlike the shipped
    arms, whose redundant pitch joints only enter through their sum)."""
    p = tmp_path_factory.mktemp("plants") / "synth_k4.yaml"
    p.write_text(SYNTH4)
    return model(str(p))


def _free(vm, fixed=()):
    last = vm.desc.tool.parent
    return [i for i in range(vm.k)
            if i not in fixed and i <= last and vm.desc.joints[i].kind == "revolute"]


def _target_from(vm, psi, eta):
    return ik.rz(psi) @ vm.tool_in_body(eta)[0]


def _quat(R):
    return Rotation.from_matrix(R).as_quat()


def test_quat_matrix_and_jr_inv_match_their_definitions():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4) * rng.uniform(0.1, 3.0)
        np.testing.assert_allclose(ik._quat_matrix(q), Rotation.from_quat(q).as_matrix(),
                                   atol=1e-15)
    for r in [np.zeros(3), np.array([1e-6, -2e-6, 3e-6]), rng.normal(size=3),
              2.5 * np.array([0.0, 0.6, 0.8])]:
        # log(exp(r) exp(δ)) ≈ r + Jr⁻¹ δ
        R = Rotation.from_rotvec(r)
        h = 1e-7
        num = np.column_stack([((R * Rotation.from_rotvec(h * e)).as_rotvec() -
                                (R * Rotation.from_rotvec(-h * e)).as_rotvec()) / (2 * h)
                               for e in np.eye(3)])
        np.testing.assert_allclose(ik._jr_inv(r), num, atol=1e-6)


def test_orientation_cache_follows_in_place_changes(synth4):
    vm = synth4
    free = _free(vm)
    R = _target_from(vm, 0.3, np.array([0.2, -0.1, 0.4, 0.3]))
    ori = ik._Orientation(vm, R, np.zeros(vm.k), free)
    x = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    c1 = ori(x)[0].copy()
    x[2] += 0.5  # the same array object, another value
    c2 = ori(x)[0].copy()
    assert np.linalg.norm(c1 - c2) > 1e-3
    eta = np.zeros(vm.k)
    eta[free] = x[1:]
    R_bt, _ = vm.tool_in_body(eta)
    np.testing.assert_allclose(c2, ik.rotvec(R.T @ ik.rz(x[0]) @ R_bt), atol=1e-14)


@pytest.mark.parametrize("name", ["am4dof_camera", "synth4"])
def test_jacobian_and_constraint_hessian_match_finite_differences(name, synth4):
    vm = synth4 if name == "synth4" else model(name)
    free = _free(vm)
    rng = np.random.default_rng(1)
    for _ in range(5):
        eta = rng.uniform(0.6 * vm.eta_lower, 0.6 * vm.eta_upper)
        psi = rng.uniform(-np.pi, np.pi)
        x = np.r_[psi, eta[free]]
        ori = ik._Orientation(vm, _target_from(vm, psi, eta), eta, free)
        c, Jb, Jc = ori(x)
        assert np.linalg.norm(c) < 1e-12  # a zero of c: the Hessian formula's setting
        lam = rng.normal(size=3)
        h = 1e-6
        dJ, dH = [], []
        for i in range(len(x)):
            e = np.zeros(len(x))
            e[i] = h
            cp, _, Jp = (a.copy() for a in ori(x + e))
            cm, _, Jm = (a.copy() for a in ori(x - e))
            dJ.append((cp - cm) / (2 * h))
            dH.append(lam @ (Jp - Jm) / (2 * h))  # ∂(Jcᵀλ)/∂x_i
        np.testing.assert_allclose(np.column_stack(dJ), Jc, atol=1e-8)
        np.testing.assert_allclose(np.array(dH), ik._constraint_hessian(Jb, lam), atol=1e-7)


def _solve_both(vm, *args):
    """(default ik.solve, ik.solve with the fast path disabled, i.e. SciPy's TRF and SLSQP)."""
    fast = ik.solve(vm, *args)
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(ik, "_root_fast", lambda *a, **k: None)
        mp.setattr(ik, "_closest_newton", lambda *a, **k: None)
        ref = ik.solve(vm, *args)
    finally:
        mp.undo()
    return fast, ref


@pytest.mark.parametrize("name", ROOT_PLANTS + ["synth4"])
def test_fast_path_gives_the_scipy_answer_for_reachable_targets(name, synth4):
    """Targets near the previous configuration, everything inside the joint limits: the same
    configuration from both paths (to SLSQP's own accuracy on redundant arms), and on redundant
    arms the fast one satisfies the optimality conditions of the closest configuration exactly."""
    vm = synth4 if name == "synth4" else model(name)
    g = vm.desc.gripper
    rng = np.random.default_rng(2)
    lo, hi = vm.eta_lower, vm.eta_upper
    for _ in range(8):
        prev = rng.uniform(0.5 * lo + 0.5 * (lo + hi) / 2, 0.5 * hi + 0.5 * (lo + hi) / 2)
        fixed = {}
        if g is not None:
            prev[g.joint] = g.open
            fixed = {g.joint: g.open}
        prev_psi = rng.uniform(-np.pi, np.pi)
        eta = np.clip(prev + rng.normal(scale=0.15, size=vm.k), lo, hi)
        if g is not None:
            eta[g.joint] = g.open
        psi = prev_psi + rng.normal(scale=0.3)
        weights = np.r_[rng.uniform(0.1, 1.0), rng.uniform(0.3, 1.0, vm.k)]
        args = ("wp", np.array([1.0, 0.0, 2.0]), _quat(_target_from(vm, psi, eta)), prev_psi,
                prev, fixed, weights)
        fast, ref = _solve_both(vm, *args)
        free = _free(vm, fixed)
        redundant = len(free) + 1 > 3
        tol = 1e-5 if redundant else 1e-9
        assert abs(fast.psi - ref.psi) < tol
        np.testing.assert_allclose(fast.eta, ref.eta, atol=tol)
        assert fast.orientation_error_rad <= ik.ORIENTATION_TOL
        assert np.all(fast.eta >= lo) and np.all(fast.eta <= hi)
        if redundant:
            x = np.r_[fast.psi, fast.eta[free]]
            w2 = np.r_[weights[0], weights[1:][free]]
            ori = ik._Orientation(vm, _target_from(vm, psi, eta), fast.eta, free)
            _, _, Jc = ori(x)
            Z = np.linalg.svd(Jc)[2][3:].T  # tangent space of the solution manifold
            grad = w2 * (x - np.r_[prev_psi, prev[free]])
            assert np.linalg.norm(Z.T @ grad) < 1e-10
            dist = lambda c: float(np.sum(w2 * (np.r_[c.psi, c.eta[free]] -  # noqa: E731
                                                np.r_[prev_psi, prev[free]]) ** 2))
            assert dist(fast) <= dist(ref) + 1e-12


def test_unreachable_orientation_raises_the_same_error_from_both_paths():
    vm = model("quad_1dof")
    R = Rotation.from_euler("ZYX", [0.7, 0.5, 0.25]).as_matrix()  # roll: no joint about x_b
    args = ("overhang", np.array([1.0, 0.0, 2.0]), _quat(R), 0.0, np.zeros(1))
    msgs = []
    for disable in (False, True):
        mp = pytest.MonkeyPatch()
        if disable:
            mp.setattr(ik, "_root_fast", lambda *a, **k: None)
        try:
            with pytest.raises(InfeasibleError, match="Case 2") as ei:
                ik.solve(vm, *args)
        finally:
            mp.undo()
        msgs.append(str(ei.value))
    assert msgs[0] == msgs[1]
