"""The plant FMU (amplan.plant): real FMUs compiled with gcc and run through FMPy, no mocks.

Oracles: FMPy's validator; the planner's inverse dynamics (Pinocchio RNEA through flat_map)
against the FMU's forward dynamics (CasADi, no Pinocchio), instantaneously and integrated;
hover statics; energy conservation of the unforced system; the analytic first-order lag.
"""
from __future__ import annotations

import logging
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from amplan.errors import PlantError
from amplan.dynamics.flatness import flat_map, hover_inputs
from amplan.plant import build_fmu, ensure_fmu
from amplan.verify.cosim import InitialState, PlantSim
from amplan.plant import fmu as fmu_mod
from amplan.plant.cache import cached_fmu_path
from amplan.plant.cli import plant
from amplan.plant.dynamics import build_functions
from amplan.vehicle import load_vehicle

from conftest import PLANTS, ROOT, model, poly_jets

log = logging.getLogger(__name__)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """One FMU per shipped vehicle, built once per session: {name: path}."""
    d = tmp_path_factory.mktemp("fmus")
    out = {}
    for name in PLANTS:
        res = build_fmu(ROOT / "plants" / f"{name}.yaml", d / f"{name}.fmu")
        log.info("built %s in %.2f s", name, res.seconds)
        out[name] = res.path
    return out


def plan_segment(vm, seed: int, T: float = 0.2):
    """Random smooth σ(t) on [0, T] (degree 5, ascending coefficients (6, 4 + k)).

    Base CoM speed ≲ 0.5 m/s, accelerations ≲ 1–2 m/s², yaw rate ≲ 0.5 rad/s, joints moving
    ≲ 1 rad/s (prismatic ≲ 0.05 m/s) from mid-range.
    """
    rng = np.random.default_rng(seed)
    k = vm.k
    c = np.zeros((6, 4 + k))
    c[0, :3] = rng.uniform(-1, 1, 3) + [0, 0, 1.5]
    c[0, 3] = rng.uniform(-np.pi, np.pi)
    c[1:, :3] = rng.uniform(-1, 1, (5, 3)) * np.array([0.5, 0.5, 1.0, 1.0, 1.0])[:, None]
    c[1:, 3] = rng.uniform(-0.5, 0.5, 5)
    span = vm.eta_upper - vm.eta_lower
    c[0, 4:] = 0.5 * (vm.eta_lower + vm.eta_upper) + rng.uniform(-0.15, 0.15, k) * span
    c[1:, 4:] = rng.uniform(-1, 1, (5, k)) * np.minimum(span, 1.0)
    return c


def planned(vm, coef, t):
    return flat_map(vm, poly_jets(coef, t))


def initial_from_plan(st, i: int) -> InitialState:
    k = st.kin
    return InitialState(p=k.p[i], quat=k.quat[i], v=k.v[i], omega=k.omega[i], eta=k.eta[i],
                        deta=k.deta[i], rotor_thrust=st.inp.rotor_thrust[i])


# ------------------------------------------------------------------------------ the FMU file

@pytest.mark.parametrize("name", PLANTS)
def test_fmu_validates(fmus, name):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus[name])) == []
    md = read_model_description(str(fmus[name]))
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    assert md.variableNamingConvention == "structured"
    names = {v.name: v for v in md.modelVariables}
    vm = model(name)
    for i in range(vm.desc.n_rotors):
        assert names[f"rotor_thrust_cmd[{i + 1}]"].causality == "input"
        assert names[f"rotor_thrust[{i + 1}]"].unit == "N"
    for j, jt in enumerate(vm.desc.joints):
        assert names[f"joint_effort[{j + 1}]"].unit == ("N.m" if jt.kind == "revolute" else "N")
        assert names[f"joint_position[{j + 1}]"].initial == "exact"
    assert f"joint_position[{vm.k + 1}]" not in names
    assert float(names["base_quaternion[4]"].start) == 1.0
    assert names["base.mass"].causality == "parameter"
    assert names["base_acceleration[1]"].initial == "calculated"
    assert md.defaultExperiment.stepSize is not None
    import zipfile

    files = zipfile.ZipFile(fmus[name]).namelist()
    ident = md.coSimulation.modelIdentifier
    assert f"binaries/linux64/{ident}.so" in files
    assert {"sources/amplan_plant.c", "sources/amplan_model.c", "sources/fmi2Functions.h"} <= set(files)


def test_fmu_sources_compile_standalone(fmus, tmp_path):
    """sources/ is complete: gcc builds a library from it alone, exporting only fmi2* symbols."""
    import zipfile

    zipfile.ZipFile(fmus["am4dof_camera"]).extractall(tmp_path)
    src = tmp_path / "sources"
    so = tmp_path / "x.so"
    subprocess.run(["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared",
                    "-fvisibility=hidden", "-c", str(src / "amplan_plant.c"), "-o",
                    str(tmp_path / "p.o"), "-I", str(src)], check=True)
    subprocess.run(["gcc", "-O1", "-fPIC", "-shared", "-fvisibility=hidden", str(src / "amplan_plant.c"),
                    str(src / "amplan_model.c"), "-I", str(src), "-o", str(so), "-lm"], check=True)
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True)
    if nm.returncode == 0:
        syms = {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}
        assert syms and all(s.startswith("fmi2") for s in syms), sorted(syms)


# ------------------------------------------------------------------------------ hover

@pytest.mark.parametrize("name", PLANTS)
def test_hover_inputs_keep_the_vehicle_still(fmus, name):
    vm = model(name)
    eta = np.clip(np.zeros(vm.k), vm.eta_lower, vm.eta_upper)
    h = hover_inputs(vm, eta)
    p0 = np.array([1.0, -2.0, 3.0])
    with PlantSim(fmus[name], InitialState(p=p0, eta=eta, rotor_thrust=h.rotor_thrust[0])) as sim:
        for _ in range(250):
            sim.step(0.004, h.rotor_thrust[0], h.tau_eta[0])
        s = sim.state()
    assert s.t == pytest.approx(1.0)
    assert np.abs(s.p - p0).max() < 1e-6
    assert np.all(np.abs(s.eta - eta) < 1e-6)
    assert np.abs(s.quat - [0, 0, 0, 1]).max() < 1e-6


@pytest.mark.parametrize("name", PLANTS)
def test_default_start_values_hover(fmus, name):
    """The FMU's own start values (its model, no planner code) are a hover."""
    with PlantSim(fmus[name]) as sim:
        s0 = sim.state()
        cmd = s0.rotor_thrust.copy()
        for _ in range(100):
            sim.step(0.01, cmd)
        s = sim.state()
    vm = model(name)
    h = hover_inputs(vm, s0.eta)
    np.testing.assert_allclose(cmd, h.rotor_thrust[0], atol=1e-9)
    assert np.abs(s.p).max() < 1e-6 and np.abs(s0.a).max() < 1e-9


# ------------------------------------------------------------------------------ forward vs inverse

@pytest.mark.parametrize("name,seed", [("am4dof_camera", 1), ("am4dof_camera", 2),
                                       ("am3dof_gripper", 3), ("am3dof_gripper", 4),
                                       ("quad_1dof", 5), ("quad_boom", 6)])
def test_accelerations_match_inverse_dynamics(fmus, name, seed):
    """At planner states, the planner's inputs make the FMU accelerate exactly as planned."""
    vm = model(name)
    coef = plan_segment(vm, seed)
    t = np.linspace(0.0, 0.2, 5)
    st = planned(vm, coef, t)
    kin, inp = st.kin, st.inp
    worst = 0.0
    with PlantSim(fmus[name], initial_from_plan(st, 0), {"rotor_time_constant": 1e-6}) as sim:
        for i in range(len(t)):
            if i:
                sim.reset(initial_from_plan(st, i), {"rotor_time_constant": 1e-6})
            sim.set_inputs(inp.rotor_thrust[i], inp.tau_eta[i])
            s = sim.state()
            for got, want in ((s.a, kin.a[i]), (s.alpha, kin.alpha[i]), (s.ddeta, kin.ddeta[i])):
                if want.size:
                    err = np.abs(got - want).max() / max(1.0, np.abs(want).max())
                    worst = max(worst, err)
                    assert err < 1e-6, (got, want)
            R = s.R
            np.testing.assert_allclose(R, kin.R[i], atol=1e-12)
            R_bt, p_bt = vm.tool_in_body(kin.eta[i])
            np.testing.assert_allclose(s.tool_position, kin.p[i] + kin.R[i] @ p_bt, atol=1e-12)
            q = s.tool_quaternion
            from scipy.spatial.transform import Rotation

            np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), kin.R[i] @ R_bt, atol=1e-12)
    log.info("%s seed %d: forward vs inverse max relative acceleration error %.2e", name, seed, worst)


@pytest.mark.parametrize("name,seed", [("am4dof_camera", 11), ("am3dof_gripper", 12)])
def test_integrated_motion_follows_the_plan(fmus, name, seed):
    """0.2 s open loop at 1 kHz (inputs sampled mid-step) stays on the plan to ≤ 1e-4 m."""
    vm = model(name)
    coef = plan_segment(vm, seed)
    h, n = 1e-3, 200
    grid = planned(vm, coef, np.arange(n + 1) * h)
    mid = planned(vm, coef, (np.arange(n) + 0.5) * h)
    err_p = err_eta = err_att = 0.0
    with PlantSim(fmus[name], initial_from_plan(grid, 0), {"rotor_time_constant": 1e-6}) as sim:
        for i in range(n):
            sim.step(h, mid.inp.rotor_thrust[i], mid.inp.tau_eta[i])
            s = sim.state()
            err_p = max(err_p, np.abs(s.p - grid.kin.p[i + 1]).max())
            err_eta = max(err_eta, np.abs(s.eta - grid.kin.eta[i + 1]).max())
            dR = s.R.T @ grid.kin.R[i + 1]
            err_att = max(err_att, np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
    log.info("%s: 0.2 s open loop, max |Δp| %.2e m, |Δη| %.2e, attitude %.2e rad",
             name, err_p, err_eta, err_att)
    assert s.t == pytest.approx(0.2)
    assert err_p <= 1e-4 and err_eta <= 1e-4 and err_att <= 1e-4
    moved = np.abs(grid.kin.p[-1] - grid.kin.p[0]).max()
    assert moved > 0.02  # the plan does move: the comparison is not trivial


@pytest.mark.parametrize("name", ["am4dof_camera", "am3dof_gripper"])
def test_unforced_motion_conserves_energy(fmus, name):
    """Zero thrust and efforts: T + V is constant (checks Coriolis terms without Pinocchio)."""
    vm = model(name)
    rng = np.random.default_rng(7)
    init = InitialState(omega=rng.uniform(-2, 2, 3), v=rng.uniform(-1, 1, 3),
                        eta=0.5 * (vm.eta_lower + vm.eta_upper), deta=rng.uniform(-2, 2, vm.k) *
                        np.minimum(vm.eta_upper - vm.eta_lower, 1.0), rotor_thrust=np.zeros(4))
    with PlantSim(fmus[name], init, {"rotor_time_constant": 0.0}) as sim:
        s0 = sim.state()
        e0 = s0.kinetic_energy + s0.potential_energy
        drift = 0.0
        for _ in range(100):
            sim.step(0.005, np.zeros(4), np.zeros(vm.k))
            s = sim.state()
            drift = max(drift, abs(s.kinetic_energy + s.potential_energy - e0))
    assert s0.kinetic_energy > 0.1 and abs(s.potential_energy - s0.potential_energy) > 1.0
    assert drift < 1e-8 * (1 + s0.kinetic_energy), drift


def test_mass_matrix_is_the_kinetic_energy_hessian():
    import casadi as ca

    desc = load_vehicle(ROOT / "plants" / "am3dof_gripper.yaml")
    fns = build_functions(desc)
    rng = np.random.default_rng(3)
    x = rng.normal(size=fns.nx)
    x[3:7] /= np.linalg.norm(x[3:7])
    P = fns.param_defaults
    M = np.array(fns.mass_matrix(x, P))
    xs = ca.SX.sym("x", fns.nx)
    nu = ca.vertcat(xs[7:13], xs[13 + fns.k:])
    H = ca.Function("H", [xs], [ca.hessian(fns.kinetic(xs, P), nu)[0]])
    np.testing.assert_allclose(M, np.array(H(x)), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(M) > 0)


# ------------------------------------------------------------------------------ FMU services

def test_fmu_state_round_trip(fmus):
    vm = model("am3dof_gripper")
    h = hover_inputs(vm, np.array([0.5, -0.5, 0.3, 0.02]))
    cmd = h.rotor_thrust[0] * np.array([1.01, 0.99, 1.0, 1.02])
    with PlantSim(fmus["am3dof_gripper"], InitialState(eta=[0.5, -0.5, 0.3, 0.02])) as sim:
        for _ in range(10):
            sim.step(0.004, cmd, h.tau_eta[0])
        snap = sim.get_fmu_state()
        t_snap = sim.t
        for _ in range(25):
            sim.step(0.004, cmd * 1.05, h.tau_eta[0] * 0.5)
        a = sim.state()
        fmu = sim.fmu
        blob = fmu.serializeFMUstate(snap)
        sim.set_fmu_state(snap)
        assert sim.t == t_snap
        for _ in range(25):
            sim.step(0.004, cmd * 1.05, h.tau_eta[0] * 0.5)
        b = sim.state()
        sim.free_fmu_state(snap)
        snap2 = fmu.deSerializeFMUstate(blob)
        sim.set_fmu_state(snap2)
        for _ in range(25):
            sim.step(0.004, cmd * 1.05, h.tau_eta[0] * 0.5)
        c = sim.state()
        sim.free_fmu_state(snap2)
    for x in (b, c):
        assert x.t == a.t
        for f in ("p", "quat", "v", "omega", "eta", "deta", "rotor_thrust", "a", "tool_position"):
            np.testing.assert_array_equal(getattr(x, f), getattr(a, f))
    assert np.abs(a.p).max() > 1e-3  # the vehicle moved in between


def test_rotor_saturation(fmus):
    vm = model("am4dof_camera")
    fmax = vm.f_max
    with PlantSim(fmus["am4dof_camera"], parameters={"rotor_time_constant": 0.03}) as sim:
        cmd = np.array([2.0, -5.0, 1.5, 0.5]) * fmax
        lo, hi = np.inf, -np.inf
        for _ in range(125):
            sim.step(0.004, cmd)
            f = sim.state().rotor_thrust
            lo, hi = min(lo, f.min()), max(hi, f.max())
        f = sim.state().rotor_thrust
    assert lo >= 0.0 and hi <= fmax.max()
    np.testing.assert_allclose(f, [fmax[0], 0.0, fmax[2], 0.5 * fmax[3]], atol=1e-5)
    with PlantSim(fmus["am4dof_camera"], parameters={"rotor_time_constant": 0.0}) as sim:
        sim.set_inputs(np.array([30.0, -1.0, 7.0, 18.0]))
        np.testing.assert_array_equal(sim.state().rotor_thrust, [18.0, 0.0, 7.0, 18.0])
    with PlantSim(fmus["am4dof_camera"], parameters={"rotor_max_thrust": [10, 10, 10, 10],
                                                     "rotor_time_constant": 0.0}) as sim:
        sim.step(0.004, np.full(4, 15.0))
        np.testing.assert_array_equal(sim.state().rotor_thrust, np.full(4, 10.0))


@pytest.mark.parametrize("tau", [0.03, 0.05])
def test_rotor_lag_time_constant(fmus, tau):
    f0 = np.array([4.0, 5.0, 6.0, 7.0])
    f1 = np.array([12.0, 8.0, 2.0, 7.0])
    with PlantSim(fmus["am4dof_camera"], InitialState(rotor_thrust=f0),
                  {"rotor_time_constant": tau}) as sim:
        sim.step(tau, f1)                       # one call, several RK4 sub-steps
        frac1 = (sim.state().rotor_thrust - f0)[:3] / (f1 - f0)[:3]
        for _ in range(10):
            sim.step(tau / 10, f1)              # ten calls
        frac2 = (sim.state().rotor_thrust - f0)[:3] / (f1 - f0)[:3]
    np.testing.assert_allclose(frac1, 1 - np.exp(-1), rtol=1e-12)   # 63.2 % after τ
    np.testing.assert_allclose(frac2, 1 - np.exp(-2), rtol=1e-12)


def test_step_speed(fmus):
    vm = model("am4dof_camera")
    h = hover_inputs(vm, np.zeros(4))
    with PlantSim(fmus["am4dof_camera"], InitialState(rotor_thrust=h.rotor_thrust[0])) as sim:
        n = 1000
        t0 = time.perf_counter()
        for _ in range(n):
            sim.step(0.004, h.rotor_thrust[0], h.tau_eta[0])
        us_step = (time.perf_counter() - t0) / n * 1e6
        t0 = time.perf_counter()
        for _ in range(n):
            sim.state()
        us_state = (time.perf_counter() - t0) / n * 1e6
    log.info("doStep(4 ms, 4 RK4 sub-steps) incl. setReal: %.1f µs; state(): %.1f µs",
             us_step, us_state)
    assert us_step < 500 and us_state < 500


# ------------------------------------------------------------------------------ errors

def test_bad_names_and_sizes(fmus):
    path = fmus["am4dof_camera"]
    with pytest.raises(PlantError, match=r"unknown parameter 'rotor_time_constnat'.*"
                                         r"did you mean rotor_time_constant"):
        PlantSim(path, parameters={"rotor_time_constnat": 0.1})
    with pytest.raises(PlantError, match=r"'rotor_thrust_cmd\[1\]' is not a parameter"):
        PlantSim(path, parameters={"rotor_thrust_cmd[1]": 1.0})
    with pytest.raises(PlantError, match=r"'eta' \(joint_position\) needs 4 values, got 3"):
        PlantSim(path, InitialState(eta=[0, 0, 0]))
    with pytest.raises(TypeError, match="unrecognized initial-state keys: position"):
        PlantSim(path, {"position": [0, 0, 0]})
    with pytest.raises(PlantError, match="no such FMU"):
        PlantSim(path.with_name("missing.fmu"))


def test_fmu_rejects_bad_setup_and_inputs(fmus):
    path = fmus["am4dof_camera"]
    with pytest.raises(PlantError, match=r"fmi2ExitInitializationMode.*link\[2\]\.mass must be > 0"):
        PlantSim(path, parameters={"link[2].mass": -0.1})
    with pytest.raises(PlantError, match="base_quaternion has zero norm"):
        PlantSim(path, InitialState(quat=[0, 0, 0, 0]))
    with PlantSim(path) as sim:
        with pytest.raises(PlantError, match=r"inputs need 4 rotor thrusts and 4 joint efforts"):
            sim.step(0.004, [1.0, 2.0, 3.0])
        with pytest.raises(PlantError, match="fmi2DoStep.*an input is not finite"):
            sim.step(0.004, [np.nan, 1, 1, 1])
    with PlantSim(path) as sim:
        with pytest.raises(Exception, match="fmi2SetReal"):
            sim.fmu.setReal([sim.vr["base_position[1]"]], [1.0])  # states only before init
        with pytest.raises(PlantError, match="step size must be > 0"):
            sim.step(0.0, np.zeros(4))


def test_two_instances_are_independent_and_keep_their_own_log(fmus):
    path = fmus["am4dof_camera"]
    with PlantSim(path, instance_name="a") as a, PlantSim(path, instance_name="b") as b:
        cmd = a.state().rotor_thrust
        for _ in range(10):
            a.step(0.004, cmd * 1.1)
            b.step(0.004, cmd)
        assert a.state().p[2] > 1e-4 and abs(b.state().p[2]) < 1e-9
        with pytest.raises(PlantError, match="step size must be > 0 s, got -1"):
            b.step(-1.0, cmd)
        with pytest.raises(PlantError, match="an input is not finite"):
            a.step(0.004, cmd * np.inf)


def test_from_vehicle_uses_the_cache(tmp_path):
    with PlantSim.from_vehicle(ROOT / "plants" / "quad_boom.yaml", tmp_path) as sim:
        assert sim.k == 0 and sim.n_rotors == 4 and sim.path.parent == tmp_path
        sim.step(0.004, sim.state().rotor_thrust)


def test_guid_mismatch_is_reported(fmus, tmp_path):
    import zipfile

    src = zipfile.ZipFile(fmus["quad_boom"])
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'guid="[^"]+"', b'guid="{00000000-0000-0000-0000-000000000000}"', data)
            zf.writestr(item, data)
    with pytest.raises(PlantError, match=r"fmi2Instantiate failed.*GUID mismatch: expected \{"):
        PlantSim(bad)


def test_parameters_change_the_dynamics(fmus):
    """A heavier base with the same thrusts accelerates downwards by the expected amount."""
    vm = model("quad_boom")
    h = hover_inputs(vm, np.zeros(0))
    m = vm.desc.base.mass
    with PlantSim(fmus["quad_boom"], InitialState(rotor_thrust=h.rotor_thrust[0]),
                  {"base.mass": 2 * m}) as sim:
        sim.set_inputs(h.rotor_thrust[0])
        a = sim.state().a
    assert a[2] == pytest.approx(-9.80665 / 2, rel=1e-9)


# ------------------------------------------------------------------------------ cache and CLI

def test_cache_builds_once_and_rebuilds_when_stale(tmp_path, monkeypatch):
    desc = load_vehicle(ROOT / "plants" / "quad_boom.yaml")
    first = ensure_fmu(desc, tmp_path)
    assert not first.cached and first.path == cached_fmu_path(desc, tmp_path)
    assert first.path.name == f"quad_boom-{desc.sha256[:12]}.fmu"
    mtime = first.path.stat().st_mtime_ns
    again = ensure_fmu(desc, tmp_path)
    assert again.cached and again.path.stat().st_mtime_ns == mtime and again.key == first.key
    monkeypatch.setattr(fmu_mod, "GENERATOR_VERSION", "test-bump")
    third = ensure_fmu(desc, tmp_path)
    assert not third.cached and third.key != first.key
    assert sorted(p.name for p in tmp_path.iterdir()) == [first.path.name]  # no temp files left


def test_cli_build(tmp_path):
    out = tmp_path / "qb.fmu"
    r = CliRunner().invoke(plant, ["build", str(ROOT / "plants" / "quad_boom.yaml"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert out.is_file() and "built in" in r.output
    r = CliRunner().invoke(plant, ["build", str(ROOT / "plants" / "quad_boom.yaml"), "-o", str(out)])
    assert r.exit_code == 0 and "up to date" in r.output
    p = subprocess.run([sys.executable, "-c", "from amplan.plant.cli import plant; plant()",
                        "build", str(tmp_path / "nope.yaml")], capture_output=True, text=True,
                       cwd=ROOT)
    assert p.returncode == 2 and "no such file" in p.stderr
