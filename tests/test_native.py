"""The compiled flatness map (amplan/dynamics/flatmap.c) against the numpy reference.

Every column of both value tables (kinematic and input margins) on random multi-piece Bernstein
paths, for every shipped vehicle and random synthetic arms (unaligned axes, rotated origins,
prismatic joints, k = 0 … 7), with and without corridor boxes; the same singularity errors; the
same planned durations and bindings on every shipped mission; and the build cache.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from amplan.plan.constraints import (SegmentConstraints, _Columns, _margins, _stacked_ctrl, _Table,
                                     control_samples, path_jets)
from amplan.errors import SingularityError
from amplan.dynamics.flatness import FlatJets, partial_kinematics, complete
from amplan.mission.types import Box, Limits
from amplan.dynamics import flatmap
from amplan.plan.poly import PiecewisePath

from conftest import PLANTS, ROOT, model
from test_vdyn import synthetic_vehicle

REL = 1e-11


def asymmetric_limits():
    """am4dof_camera with velocity and effort limits that are pairs [lower, upper]."""
    from amplan.vehicle import VehicleModel
    from amplan.vehicle.loader import parse_vehicle
    from amplan.yamlio import parse_yaml

    text = (ROOT / "plants" / "am4dof_camera.yaml").read_text()
    text = text.replace("velocity: 5.5, effort: 6.0}", "velocity: [-2.0, 5.5], effort: [-3.0, 6.0]}")
    text = text.replace("velocity: 5.5, effort: 2.5}", "velocity: [-5.5, 1.5], effort: [-2.5, 0.8]}")
    return VehicleModel(parse_vehicle(parse_yaml(text, "asymmetric.yaml")))


def vehicles():
    rng = np.random.default_rng(77)
    return ([(n, model(n)) for n in PLANTS] + [("asymmetric_limits", asymmetric_limits())]
            + [(f"synthetic_k{k}", synthetic_vehicle(rng, k)) for k in (0, 1, 3, 7)])


VEHICLES = vehicles()
IDS = [n for n, _ in VEHICLES]
LIMITS = Limits(corridor=None, base_velocity=np.array([2.0, 2.5, 1.5]),
                body_rate=np.array([1.2, 1.0, 0.8]), tilt=0.5)


def random_path(rng, vm, pieces: int, order: int = 9) -> PiecewisePath:
    """A random path whose control points wander around a hover point (joints mid-range)."""
    n_out = 4 + vm.k
    ctrl = np.cumsum(rng.normal(size=(pieces, order + 1, n_out)) * 0.05 / pieces, axis=1)
    ctrl[:, :, 4:] += 0.5 * (vm.eta_lower + vm.eta_upper)
    breaks = np.linspace(0.0, 1.0, pieces + 1)
    breaks[1:-1] += rng.uniform(-0.1, 0.1, pieces - 1) / pieces  # unequal pieces
    return PiecewisePath(ctrl, breaks)


def boxes_for(rng, pieces):
    out = []
    for _ in range(pieces):
        lo = rng.uniform(-3.0, -1.0, 3)
        out.append(Box(lo, lo + rng.uniform(1.5, 5.0, 3)))
    return tuple(out)


def close(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    err = np.abs(a - b).max() / max(1.0, np.abs(b).max()) if b.size else 0.0
    assert err <= REL, f"{what}: relative error {err:.3g}"


def tables_numpy(sc, path, T, s):
    pk = partial_kinematics(sc.vm, FlatJets(s * T, *path_jets(path, s, T)))
    return sc._kinematic_values(path, s, pk), sc._input_values(complete(pk))


def tables_native(sc, path, T, s):
    code, _, jets, kin, inp = sc._native.run(_stacked_ctrl(path, 5),
                                             np.ascontiguousarray(path.breaks), s, T, 3)
    assert code == 0
    return _Table(kin, sc._kin_cols).split(), _Table(inp, sc._inp_cols).split(), jets


@pytest.mark.parametrize("name,vm", VEHICLES, ids=IDS)
@pytest.mark.parametrize("pieces", [1, 3])
def test_every_column_matches_the_numpy_reference(name, vm, pieces):
    rng = np.random.default_rng(zlib.crc32(f"{name}/{pieces}".encode()))
    for trial in range(3):
        path = random_path(rng, vm, pieces)
        boxes = boxes_for(rng, pieces) if trial != 1 else None
        ref = SegmentConstraints(vm, LIMITS, boxes, backend="numpy")
        nat = SegmentConstraints(vm, LIMITS, boxes, backend="native")
        assert nat.backend == "native" and ref.backend == "numpy"
        T = float(rng.uniform(3.0, 8.0))
        s = np.union1d(control_samples(T, 20.0), rng.uniform(0, 1, 30))
        kin_r, inp_r = tables_numpy(ref, path, T, s)
        kin_n, inp_n, jets = tables_native(nat, path, T, s)
        # the jets themselves
        for d, x in enumerate(path_jets(path, s, T)):
            close(jets[:, d * (4 + vm.k):(d + 1) * (4 + vm.k)], x, f"σ-jet {d}")
        for ref_t, nat_t in ((kin_r, kin_n), (inp_r, inp_n)):
            assert list(ref_t) == list(nat_t)
            for c in ref_t:
                if ref_t[c] is None:
                    assert nat_t[c] is None, c
                    continue
                close(nat_t[c][0], ref_t[c][0], f"{name} {c}")
                assert nat_t[c][1] == ref_t[c][1], c
        # and the Evaluations built from them
        a, b = ref.evaluate(path, T, s), nat.evaluate(path, T, s)
        assert list(a.margins) == list(b.margins)
        for c in a.margins:
            assert abs(a.margins[c].value - b.margins[c].value) <= REL * 10 or \
                a.margins[c].value == b.margins[c].value, c
            assert a.margins[c].sample == b.margins[c].sample and \
                a.margins[c].detail == b.margins[c].detail, c
        assert b.kin is None and a.kin is not None


def test_table_margins_equal_the_per_constraint_reduction():
    """`_Table.margins` (all groups in a few array operations) gives what `_margins` gives on
    the same values as a dict (`_worst` per constraint): values, worst samples, labels and
    profiles, with ties (first wins), NaN, a `head` and absent constraints."""
    rng = np.random.default_rng(11)
    cols = _Columns([("a", ["a1", "a2"]), ("none", None), ("b", ["b1"]), ("c", ["c1", "c2", "c3"])])
    for trial in range(200):
        N = int(rng.integers(0, 12))
        tab = np.round(rng.normal(size=(N, 6)), 1)  # coarse: ties are common
        if trial % 7 == 0 and N:
            tab[rng.integers(N), rng.integers(6)] = np.nan
        head = None if trial % 3 else int(rng.integers(0, N + 1))
        t = _Table(tab, cols)
        p1, p2 = {}, {}
        got, want = _margins(t, head, p1), _margins(t.split(), head, p2)
        assert list(got) == list(want)
        for n in want:
            g, w = got[n], want[n]
            assert (g.value == w.value or (np.isnan(g.value) and np.isnan(w.value))) and \
                g.sample == w.sample and g.detail == w.detail, (trial, n, g, w)
        assert p1.keys() == p2.keys()
        for n in p2:
            np.testing.assert_array_equal(p1[n], p2[n])


@pytest.mark.parametrize("name", ["quad_boom", "am4dof_camera"])
def test_singularities_are_reported_alike(name):
    """Free fall (p̈_z + g ≤ 0) and non-finite jets give the same Evaluation in both backends:
    a −inf total-thrust margin at the same sample."""
    vm = model(name)
    rng = np.random.default_rng(3)
    path = random_path(rng, vm, 1)
    ctrl = path.ctrl.copy()
    ctrl[0, 4:6, 2] -= 40.0  # a deep dip in z: p̈_z ≪ −g somewhere
    falling = PiecewisePath(ctrl, path.breaks)
    ctrl2 = path.ctrl.copy()
    ctrl2[0, 3, 0] = np.nan
    broken = PiecewisePath(ctrl2, path.breaks)
    for p, what in ((falling, "free fall"), (broken, "non-finite")):
        s = control_samples(1.0, 20.0)
        evs = [SegmentConstraints(vm, LIMITS, None, backend=b).screen_split(p, 1.0, s, 5)
               for b in ("numpy", "native")]
        (a, ah, pa), (b, bh, pb) = evs
        assert pa is None and pb is None, what
        assert a.margins == b.margins and ah.margins == bh.margins, what
        # free fall is named by the total thrust at its minimum (a non-finite jet: no state)
        assert a.margins["total_thrust"].value == -np.inf, what
        assert a.margins["total_thrust"].detail == ("min" if what == "free fall" else
                                                    "NaN or inf in σ-jets"), what
    with pytest.raises(SingularityError):
        partial_kinematics(vm, FlatJets(s, *path_jets(falling, s, 1.0)))


def test_planned_durations_and_bindings_equal_the_reference():
    """Every shipped mission with the compiled map and with the numpy reference (in a
    subprocess, where AMPLAN_FLATMAP=numpy selects it): in both modes the same T (to the
    millisecond grid) and binding constraint on every segment, and in optimal mode the same
    optimizer decisions: its proposed duration (before the certificate) to 1e-9, the maps
    differing by ~1e-13."""
    code = r"""
import json, sys
from pathlib import Path
from amplan.mission import load_missions
from amplan.plan.planner import plan_mission
out = []
for f in sorted(Path(sys.argv[1]).glob("*.yaml")):
    for mode in ("optimal", "presolve"):
        for m in load_missions(f):
            res = plan_mission(m, mode=mode, toppra=False)
            out += [[m.name, mode, s.name, round(s.T, 6), s.binding,
                     s.optimizer.proposed_T if s.optimizer else None] for s in res.segments]
print(json.dumps(out))
"""
    got = {}
    for backend in ("numpy", "native"):
        env = dict(os.environ, AMPLAN_FLATMAP=backend)
        proc = subprocess.run([sys.executable, "-c", code, str(ROOT / "tasks")], env=env,
                              capture_output=True, text=True, cwd=ROOT, timeout=1200)
        assert proc.returncode == 0, proc.stderr
        got[backend] = json.loads(proc.stdout)
    a, b = got["numpy"], got["native"]
    assert len(a) == len(b) > 40
    assert [x[:5] for x in a] == [x[:5] for x in b]
    opt = [(x[5], y[5]) for x, y in zip(a, b) if x[1] == "optimal" and x[5] is not None]
    assert len(opt) > 20
    assert all(y is not None and abs(x - y) <= 1e-9 * x for x, y in opt), opt


def test_backend_selection_and_errors():
    vm = model(PLANTS[0])
    with pytest.raises(ValueError, match="unknown flatness-map backend"):
        SegmentConstraints(vm, LIMITS, None, backend="casadi")
    assert SegmentConstraints(vm, LIMITS, None).backend == "native"
    assert flatmap.available()


def test_build_cache_builds_once_atomically(tmp_path):
    """AMPLAN_NATIVE_DIR gets the library and nothing else (the temporary file is renamed into
    place, an earlier source's build is removed); a second process loads it without compiling
    again; an unwritable one gives the numpy fallback with a warning."""
    code = ("from amplan.dynamics import flatmap; lib = flatmap.library(); "
            "print(lib._name if lib is not None else 'none')")
    d = tmp_path / "cache"
    d.mkdir()
    (d / "flatmap-0123456789abcdef.so").write_bytes(b"an earlier source's build")  # pruned
    env = dict(os.environ, AMPLAN_NATIVE_DIR=str(d), AMPLAN_FLATMAP="native")
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    built = Path(first.stdout.strip())
    assert built.parent == d and built.is_file()
    assert [p.name for p in d.iterdir()] == [built.name]
    mtime = built.stat().st_mtime_ns
    again = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert again.stdout.strip() == str(built) and built.stat().st_mtime_ns == mtime
    if os.geteuid() == 0:
        return  # root writes anywhere
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        r = subprocess.run([sys.executable, "-c", code],
                           env=dict(env, AMPLAN_NATIVE_DIR=str(ro / "sub")),
                           capture_output=True, text=True)
        assert r.returncode == 0 and r.stdout.strip() == "none"
        assert "compiled flatness map is unavailable" in r.stderr
    finally:
        ro.chmod(0o700)


PLANTED_C = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen(MARKER, "w"); if (f) { fputs("ran", f); fclose(f); }
}
"""


def test_a_library_someone_else_could_have_written_is_never_loaded(tmp_path):
    """A shared cache folder (the temporary folder's, say) may hold a library of the expected
    name that another user left there: one in a folder writable by others is not loaded (the
    numpy map is used, with a warning naming why); a library file writable by others in this
    user's own folder is not loaded either, but replaced by a fresh build. The planted library
    runs a constructor on load that writes a marker: the marker must never appear."""
    import shutil

    cc = shutil.which("gcc")
    name = f"flatmap-{flatmap._key(cc)}.so"
    marker = tmp_path / "marker"
    src = tmp_path / "planted.c"
    src.write_text(f'#define MARKER "{marker}"\n' + PLANTED_C)
    code = ("import logging; logging.basicConfig(); "   # amplan's log, as the CLI shows it
            "from amplan.dynamics import flatmap; lib = flatmap.library(); "
            "print(lib._name if lib is not None else 'none')")

    shared = tmp_path / "shared"
    shared.mkdir()
    subprocess.run([cc, "-shared", "-fPIC", str(src), "-o", str(shared / name)], check=True)
    shared.chmod(0o777)
    env = dict(os.environ, AMPLAN_NATIVE_DIR=str(shared), AMPLAN_FLATMAP="native")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "none" and not marker.exists()
    assert "is writable by others (mode 777)" in r.stderr, r.stderr

    own = tmp_path / "own"
    own.mkdir(mode=0o700)
    subprocess.run([cc, "-shared", "-fPIC", str(src), "-o", str(own / name)], check=True)
    (own / name).chmod(0o666)
    r = subprocess.run([sys.executable, "-c", code], env=dict(env, AMPLAN_NATIVE_DIR=str(own)),
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(own / name) and not marker.exists()
    assert (own / name).stat().st_mode & 0o022 == 0   # the fresh build, this user's only
    assert "not loading" in r.stderr and "writable by others (mode 666)" in r.stderr


def test_numpy_fallback_when_no_compiler(tmp_path):
    """No gcc: one warning on stderr, and the numpy reference is used."""
    code = "from amplan.dynamics import flatmap; print(flatmap.available())"
    env = dict(os.environ, CC="no-such-compiler-amplan", AMPLAN_NATIVE_DIR=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0
    assert r.stdout.strip() == "False"
    assert r.stderr.count("compiled flatness map is unavailable") == 1 and "numpy" in r.stderr


def test_a_vehicle_beyond_the_compiled_sizes_uses_the_numpy_map():
    """flatmap.c has fixed buffers (32 joints, 64 rotors): a 33-joint arm is planned with the
    numpy map (no error), and asking for the compiled one says why not."""
    vm = synthetic_vehicle(np.random.default_rng(5), flatmap.MAX_JOINTS + 1)
    sc = SegmentConstraints(vm, LIMITS, None)
    assert sc.backend == "numpy"
    path = random_path(np.random.default_rng(6), vm, 1)
    ev = sc.evaluate(path, 6.0, control_samples(6.0, 20.0))
    assert set(ev.margins) >= {"joint_torque", "body_rate"}
    with pytest.raises(flatmap.TooLarge, match="at most 32 joints"):
        SegmentConstraints(vm, LIMITS, None, backend="native")
