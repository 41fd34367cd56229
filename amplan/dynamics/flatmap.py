"""In the temporal search, replaces dynamics.flatness: 1.7× faster (bench numpy_reference).

The compiled flatness map and Table I margins (flatmap.c), built with gcc on first use.

The temporal search evaluates the constraints at a few hundred samples several times per
segment; in numpy each of those evaluations costs about 0.5 ms of per-call overhead whatever
the sample count. flatmap.c computes the same value tables as the numpy reference
(SegmentConstraints with backend "numpy") one sample at a time, in one call.

The library is compiled once per machine and source (`gcc -O2`, no fast-math and no FP
contraction, so results do not depend on the CPU's FMA support) into $AMPLAN_NATIVE_DIR when
set, else the first writable of `amplan/dynamics/_build/`, `~/.cache/amplan/native/` and the
temporary folder, atomically
(temporary file, then rename: concurrent `--jobs` workers may race, both results are equal).
A library is loaded only from a folder, and as a file, that only this user (or root) can have
written: owned by them, not writable by group or others (`_untrusted`; the temporary folder is
shared, and another user could otherwise leave a library of the expected name there first).
`AMPLAN_FLATMAP=numpy` selects the numpy reference; when gcc is missing or fails, amplan warns
once and uses the numpy reference too (the two agree to about 1e-13, tests/test_native.py).
"""
from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

SOURCE = Path(__file__).with_name("flatmap.c")
CFLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-fno-fast-math", "-ffp-contract=off")
JSTRIDE = 46  # reals per joint in the parameter block (flatmap.c)
PSTRIDE = 20  # reals per solid of the vehicle's geometry (flatmap.c, vehicle.geometry)
NON_FINITE = 1  # return codes of amplan_flatmap
FREE_FALL = 2

MAX_JOINTS = 32  # flatmap.c's MAXK


class TooLarge(ValueError):
    """A vehicle beyond flatmap.c's fixed sizes (joints), or whose rotor allocation has too
    many facets to tabulate: SegmentConstraints uses the numpy map."""


_LIB: ctypes.CDLL | None = None
_TRIED = False
_WHY = ""


def _candidates() -> list[Path]:
    env = os.environ.get("AMPLAN_NATIVE_DIR")
    if env:
        return [Path(env)]
    out = [Path(__file__).with_name("_build")]
    out.append(Path.home() / ".cache" / "amplan" / "native")
    out.append(Path(tempfile.gettempdir()) / f"amplan-native-{os.getuid()}")
    return out


def _key(cc: str) -> str:
    h = hashlib.sha256(SOURCE.read_bytes())
    h.update(" ".join(CFLAGS).encode())
    try:
        h.update(subprocess.run([cc, "--version"], capture_output=True, text=True,
                                timeout=30).stdout.encode())
    except (OSError, subprocess.SubprocessError):
        pass
    return h.hexdigest()[:16]


def _untrusted(p: Path) -> str | None:
    """Why p (a folder, or a library in one) may hold someone else's code; None when only this
    user or root can have written it."""
    st = os.stat(p)
    if st.st_uid not in (os.getuid(), 0):
        return f"{p} belongs to uid {st.st_uid}, not to this user"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"{p} is writable by others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _build(cc: str, key: str) -> Path:
    """The library for `key`: an existing one, else compiled into the first writable folder;
    only in folders, and from files, that `_untrusted` finds nothing against."""
    name = f"flatmap-{key}.so"
    errors = []
    for d in _candidates():
        if (d / name).is_file():
            why = _untrusted(d) or _untrusted(d / name)
            if why is None:
                return d / name
            errors.append(why)
            log.warning("not loading %s: %s", d / name, why)
    for d in _candidates():
        try:
            d.mkdir(mode=0o755, parents=True, exist_ok=True)
            why = _untrusted(d)
            if why is not None:
                errors.append(why)
                continue
            fd, tmp = tempfile.mkstemp(prefix=".flatmap-", suffix=".so", dir=d)
        except OSError as e:
            errors.append(f"{d}: {e}")
            continue
        os.close(fd)
        try:
            proc = subprocess.run([cc, *CFLAGS, str(SOURCE), "-o", tmp, "-lm"],
                                  capture_output=True, text=True, timeout=300)
            if proc.returncode != 0:
                tail = "\n".join(proc.stderr.strip().splitlines()[-10:])
                raise RuntimeError(f"{cc} failed (exit {proc.returncode}): {tail}")
            os.chmod(tmp, 0o755)   # whatever the umask: writable by this user only
            os.replace(tmp, d / name)
            log.debug("built %s", d / name)
            for old in d.glob("flatmap-*.so"):  # earlier sources' builds (a loaded one stays
                if old.name != name:           # mapped in its process after the unlink)
                    try:
                        old.unlink()
                    except OSError:
                        pass
            return d / name
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    raise RuntimeError("no writable folder for the compiled flatness map: " + "; ".join(errors))


def library() -> ctypes.CDLL | None:
    """The loaded library, building it first if needed; None (after one warning) when it
    cannot be built or AMPLAN_FLATMAP=numpy."""
    global _LIB, _TRIED, _WHY
    if _TRIED:
        return _LIB
    _TRIED = True
    if os.environ.get("AMPLAN_FLATMAP", "native") == "numpy":
        _WHY = "AMPLAN_FLATMAP=numpy"
        return None
    cc = shutil.which(os.environ.get("CC", "gcc"))
    try:
        if cc is None:
            raise RuntimeError(f"C compiler '{os.environ.get('CC', 'gcc')}' not found on PATH")
        lib = ctypes.CDLL(str(_build(cc, _key(cc))))
    except (RuntimeError, OSError, subprocess.SubprocessError) as e:
        _WHY = str(e)
        print(f"amplan: warning: the compiled flatness map is unavailable ({e}); "
              f"using the numpy reference (slower)", file=sys.stderr)
        return None
    ptr, i32 = ctypes.c_void_p, ctypes.c_int
    lib.amplan_flatmap.restype = i32
    lib.amplan_flatmap.argtypes = [ptr, ptr, ptr, ptr, i32, i32, ptr, i32, ctypes.c_double, i32,
                                   ptr, ptr, ptr, ptr]
    lib.amplan_columns.restype = i32
    lib.amplan_columns.argtypes = [ptr, ptr, ptr]
    _LIB = lib
    return lib


def available() -> bool:
    return library() is not None


class FlatMap:
    """The compiled map for one SegmentConstraints (vehicle, limits, corridor boxes).

    `run(X, breaks, s, T, stage)` → (code, bad sample, jets (N, 5·n_out), kinematic table
    (N, n_kin), input table (N, n_inp)); stage bit 0 fills the kinematic table, bit 1 the input
    one, bit 2 takes `jets` as given instead of evaluating the path. Columns: flatmap.c.
    """

    def __init__(self, lib: ctypes.CDLL, vm, limits, box_lo, box_hi, box_half):
        d = vm.desc
        vd = vm.vdyn
        alloc, geom = vm.alloc, vm.geometry
        if alloc.U is None:
            raise TooLarge(f"the compiled flatness map needs the facets of the rotor allocation "
                           f"({len(vm.f_max)} rotors have too many)")
        k, nrot = vm.k, len(vm.f_max)
        nbox = 0 if box_lo is None else len(box_lo)
        nhalf, nsolid, ngroup = len(alloc.b), len(geom.solids), len(geom.groups)
        self.lib, self.k, self.n_out = lib, k, 4 + k
        self.ints = np.array([k, nrot, nbox, nhalf, nsolid, ngroup,
                              *[int(j.revolute) for j in vd.joints]], dtype=np.intc)
        from .flatness import FREE_FALL_TOL, G

        P = [G, vm.m_t, vd.m_t, FREE_FALL_TOL, vd.base_mass, *vd.base_com,
             *np.asarray(vd.base_inertia).ravel()]
        for j in vd.joints:
            P += [*j.R0a, *j.R0.ravel(), *j.R0K.ravel(), *j.R0K2.ravel(), *j.p0, j.mass, *j.com,
                  *j.inertia.ravel()]
        P += [*np.column_stack([alloc.U, alloc.b]).ravel(), float(vm.f_max.sum()),
              *d.body_torque_max, *vm.eta_lower, *vm.eta_upper, *vm.eta_vel_lo, *vm.eta_vel_hi,
              *vm.eta_effort_lo, *vm.eta_effort_hi,
              limits.tilt, *limits.base_velocity, *limits.body_rate]
        if nbox:
            for lo, hi, half in zip(box_lo, box_hi, box_half):
                P += [*lo, *hi, *half]
        P += [*geom.packed().ravel()]
        self.params = np.ascontiguousarray(P, dtype=float)
        assert len(self.params) == (17 + JSTRIDE * k + 5 * nhalf + 4 + 6 * k + 7 + 9 * nbox
                                    + PSTRIDE * nsolid)
        nk, ni = ctypes.c_int(), ctypes.c_int()
        if not lib.amplan_columns(self.ints.ctypes.data, ctypes.byref(nk), ctypes.byref(ni)):
            raise TooLarge(f"the compiled flatness map takes at most {MAX_JOINTS} joints "
                           f"(this vehicle: {k})")
        self.n_kin, self.n_inp = nk.value, ni.value
        self._bad = ctypes.c_int()

    def run(self, X: np.ndarray, breaks: np.ndarray, s: np.ndarray, T: float, stage: int,
            jets: np.ndarray | None = None):
        N = len(s)
        breaks = np.ascontiguousarray(breaks, dtype=float)  # no copy when it already is
        if jets is None:
            jets = np.empty((N, 5 * self.n_out))
        kin = np.empty((N, self.n_kin)) if stage & 1 else None
        inp = np.empty((N, self.n_inp)) if stage & 2 else None
        code = self.lib.amplan_flatmap(
            self.ints.ctypes.data, self.params.ctypes.data, X.ctypes.data, breaks.ctypes.data,
            X.shape[0], X.shape[1] - 1, s.ctypes.data, N, float(T), stage, jets.ctypes.data,
            None if kin is None else kin.ctypes.data, None if inp is None else inp.ctypes.data,
            ctypes.byref(self._bad))
        if code < 0:
            raise ValueError("the compiled flatness map refused its arguments")
        return code, self._bad.value, jets, kin, inp
