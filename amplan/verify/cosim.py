"""Co-simulation of a plant FMU with FMPy's `FMU2Slave`, value references looked up by name.

    with PlantSim(fmu_path, initial_state=InitialState(p=[0, 0, 1]),
                  parameters={"rotor_time_constant": 0.02}) as sim:
        for _ in range(250):
            sim.step(0.004, rotor_cmd, joint_effort)   # 250 Hz
        s = sim.state()                                 # PlantState

`step` costs two FMI calls (fmi2SetReal of all inputs, fmi2DoStep) through preallocated ctypes
buffers, `state` one fmi2GetReal of every output. Hot loops on Python floats (amplan verify) use
`sim.fast_io(fields)` instead: step and read back chosen outputs as a list in one Python call.
Variable names: see `amplan.plant.variables`.
"""
from __future__ import annotations

import ctypes
import logging
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..errors import PlantError

log = logging.getLogger(__name__)

_ARRAYS = {  # PlantState field -> FMU array variable
    "p": "base_position", "quat": "base_quaternion", "v": "base_velocity", "omega": "body_rate",
    "eta": "joint_position", "deta": "joint_velocity", "rotor_thrust": "rotor_thrust",
    "a": "base_acceleration", "alpha": "body_angular_acceleration", "ddeta": "joint_acceleration",
    "tool_position": "tool_position", "tool_quaternion": "tool_quaternion",
}
_SCALARS = {"kinetic_energy": "kinetic_energy", "potential_energy": "potential_energy"}
_INITIAL = ("p", "quat", "v", "omega", "eta", "deta", "rotor_thrust")


@dataclass(frozen=True, eq=False)
class PlantState:
    """Plant outputs at time t (s). World vectors in E (ENU), body vectors in B (FLU).

    p, v, a: base-frame origin position (m), velocity (m/s), acceleration (m/s²), shape (3,).
    quat: R_eb as (x, y, z, w), shape (4,). omega, alpha: body rates (rad/s) and their
    derivative (rad/s²) in B, shape (3,). eta, deta, ddeta: joints (rad or m, and derivatives),
    shape (k,). rotor_thrust: actual thrusts after the lag (N), shape (2n,). tool_position (m, E),
    tool_quaternion (x, y, z, w of R_et). kinetic_energy, potential_energy: J.
    The accelerations are those at t with the inputs last set.
    """

    t: float
    p: np.ndarray
    quat: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    eta: np.ndarray
    deta: np.ndarray
    rotor_thrust: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    ddeta: np.ndarray
    tool_position: np.ndarray
    tool_quaternion: np.ndarray
    kinetic_energy: float
    potential_energy: float

    @property
    def R(self) -> np.ndarray:
        """R_eb (3, 3) from `quat`."""
        x, y, z, w = self.quat
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class InitialState:
    """Initial plant state; a None field keeps the FMU's start value (level hover at the origin).

    p (3,) m E; quat (4,) x y z w (normalized by the FMU); v (3,) m/s E; omega (3,) rad/s B;
    eta, deta (k,); rotor_thrust (2n,) N, the lag states.
    """

    p: Sequence[float] | None = None
    quat: Sequence[float] | None = None
    v: Sequence[float] | None = None
    omega: Sequence[float] | None = None
    eta: Sequence[float] | None = None
    deta: Sequence[float] | None = None
    rotor_thrust: Sequence[float] | None = None


class PlantSim:
    """One running instance of a plant FMU.

    fmu_path: the .fmu file. initial_state: an InitialState or a mapping with its field names.
    parameters: {name: value} for FMU parameters; an array parameter may be given by its base
    name with a sequence (e.g. "rotor_max_thrust": [...]). start_time: s.
    sha256: the digest the FMU must have (the cache's `BuildResult.sha256`); the file is read
    once, hashed, and only those bytes are extracted and loaded, so a file changed after the
    check never runs. `self.sha256` is the digest of what was loaded.
    Raises PlantError for a digest mismatch, unknown names, wrong sizes and failing FMI calls
    (with the FMU's log).
    """

    def __init__(self, fmu_path: str | Path, initial_state: InitialState | Mapping | None = None,
                 parameters: Mapping[str, float | Sequence[float]] | None = None, *,
                 start_time: float = 0.0, instance_name: str = "plant",
                 sha256: str | None = None):
        from fmpy.fmi2 import FMU2Slave

        self.path = Path(fmu_path)
        self._messages: list[str] = []
        self._fmu = None
        self._dir = None
        md = self._load_checked(sha256)
        self.t = float(start_time)
        try:
            self._layout(md)
            self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._dir_fmu,
                                  modelIdentifier=md.coSimulation.modelIdentifier,
                                  instanceName=instance_name)
            self._callbacks = self._make_callbacks()
            self._call("fmi2Instantiate", self._fmu.instantiate, False, self._callbacks)
            self._initialize(initial_state, parameters, start_time)
        except BaseException:
            self.close()
            raise

    def _layout(self, md) -> None:
        """Value references and the preallocated input/output buffers of this FMU."""
        if md.coSimulation is None:
            raise PlantError(f"{self.path}: not a Co-Simulation FMU")
        self.model_description = md
        self.vr: dict[str, int] = {v.name: v.valueReference for v in md.modelVariables}
        self._var = {v.name: v for v in md.modelVariables}
        missing = [n for n in ("base_position[1]", "rotor_thrust_cmd[1]", "kinetic_energy",
                               "potential_energy") if n not in self.vr]
        if missing:
            raise PlantError(f"{self.path}: not an amplan plant FMU (no {', '.join(missing)})")
        self.n_rotors = self._count("rotor_thrust_cmd")
        self.k = self._count("joint_effort")
        in_names = self._names("rotor_thrust_cmd", self.n_rotors) + self._names("joint_effort", self.k)
        self._vr_in = (ctypes.c_uint * len(in_names))(*[self.vr[n] for n in in_names])
        self._in = (ctypes.c_double * len(in_names))()
        self._in_np = np.ctypeslib.as_array(self._in)
        self._out_slices: dict[str, slice] = {}
        out_names: list[str] = []
        for fld, base in _ARRAYS.items():
            n = self._count(base)
            self._out_slices[fld] = slice(len(out_names), len(out_names) + n)
            out_names += self._names(base, n)
        for fld, name in _SCALARS.items():
            self._out_slices[fld] = slice(len(out_names), len(out_names) + 1)
            out_names.append(name)
        self._vr_out = (ctypes.c_uint * len(out_names))(*[self.vr[n] for n in out_names])
        self._out = (ctypes.c_double * len(out_names))()
        self._out_np = np.ctypeslib.as_array(self._out)

    @classmethod
    def from_vehicle(cls, vehicle, cache_dir: str | Path | None = None, **kwargs) -> PlantSim:
        """PlantSim of the cached FMU of `vehicle` (a VehicleDescription or a vehicle YAML path),
        built first if needed (see `amplan.plant.cache.ensure_fmu`). kwargs go to PlantSim."""
        from ..plant.cache import ensure_fmu

        built = ensure_fmu(vehicle, cache_dir)
        return cls(built.path, sha256=built.sha256, **kwargs)

    # ------------------------------------------------------------------ setup helpers
    def _load_checked(self, sha256: str | None):
        """Read the FMU once, check its digest, extract those bytes into a private folder
        (self._dir) and return their model description."""
        import tempfile

        from fmpy import extract, read_model_description

        from ..plant.trust import read_fmu_bytes
        from ..plant.trust import sha256 as digest

        try:
            data = read_fmu_bytes(self.path)
        except FileNotFoundError:
            raise PlantError(f"{self.path}: no such FMU") from None
        except OSError as e:
            raise PlantError(f"{self.path}: expected an FMU file, found {e.strerror or e}") from None
        self.sha256 = digest(data)
        if sha256 is not None and self.sha256 != sha256:
            raise PlantError(f"{self.path}: sha256 {self.sha256} is not the digest recorded when "
                             f"amplan built it ({sha256}): the file changed, not loading it")
        self._dir = tempfile.mkdtemp(prefix="amplan-plant-")
        copy = Path(self._dir) / "plant.fmu"
        copy.write_bytes(data)
        try:
            md = read_model_description(str(copy))
            extract(str(copy), unzipdir=str(Path(self._dir) / "fmu"))
        except Exception as e:  # FMPy and zipfile raise plain exceptions for bad archives
            self.close()
            raise PlantError(f"{self.path}: not a readable FMU ({e})") from None
        self._dir_fmu = str(Path(self._dir) / "fmu")
        return md

    def _count(self, base: str) -> int:
        n = 0
        while f"{base}[{n + 1}]" in self.vr:
            n += 1
        return n

    @staticmethod
    def _names(base: str, n: int) -> list[str]:
        return [f"{base}[{i + 1}]" for i in range(n)]

    def _make_callbacks(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

        def logger(env, instance, status, category, message):
            # amplan FMUs pass the formatted message as the format string ('%' as "%%"), so no
            # variadic-argument proxy is needed (FMPy's proxy keeps one global logger).
            text = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
            self._messages.append(text)
            del self._messages[:-20]
            log.log(logging.ERROR if status >= 3 else logging.WARNING if status else logging.DEBUG,
                    "FMU %s: %s", self.path.name, text)

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._logger_ref = cb.logger
        return cb

    def _fail(self, what: str, exc: Exception) -> PlantError:
        detail = f": {self._messages[-1]}" if self._messages else ""
        head = str(exc).rstrip(".") if "failed" in str(exc) else f"{what} failed ({exc})"
        return PlantError(f"{self.path.name}: {head}{detail}")

    def _call(self, what: str, fn, *args):
        if self._messages:
            self._messages.clear()
        try:
            return fn(*args)
        except PlantError:
            raise
        except Exception as e:  # FMPy's FMICallException
            raise self._fail(what, e) from None

    def _assignments(self, initial_state, parameters) -> list[tuple[str, float]]:
        out: list[tuple[str, float]] = []
        if initial_state is not None:
            if isinstance(initial_state, InitialState):
                items = {f.name: getattr(initial_state, f.name) for f in fields(InitialState)}
            elif isinstance(initial_state, Mapping):
                items = dict(initial_state)
                bad = sorted(set(items) - set(_INITIAL))
                if bad:
                    raise TypeError(f"unrecognized initial-state keys: {', '.join(bad)} "
                                    f"(expected some of {', '.join(_INITIAL)})")
            else:
                raise TypeError(f"initial_state must be an InitialState or a mapping, "
                                f"not {type(initial_state).__name__}")
            for key, value in items.items():
                if value is None:
                    continue
                base = _ARRAYS[key]
                n = self._count(base)
                arr = np.asarray(value, float).ravel()
                if arr.shape != (n,):
                    raise PlantError(f"initial state '{key}' ({base}) needs {n} values, got {arr.size}")
                out += list(zip(self._names(base, n), arr.tolist()))
        for name, value in (parameters or {}).items():
            if name in self._var:
                if self._var[name].causality != "parameter":
                    raise PlantError(f"'{name}' is not a parameter of {self.path.name} "
                                     f"(causality {self._var[name].causality})")
                out.append((name, float(value)))
                continue
            n = self._count(name)
            if n == 0 or self._var[f"{name}[1]"].causality != "parameter":
                import difflib

                params = [v for v, d in self._var.items() if d.causality == "parameter"]
                close = difflib.get_close_matches(name, params, 3)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                raise PlantError(f"unknown parameter '{name}' of {self.path.name}{hint}")
            arr = np.asarray(value, float).ravel()
            if arr.shape != (n,):
                raise PlantError(f"parameter '{name}' needs {n} values, got {arr.size}")
            out += list(zip(self._names(name, n), arr.tolist()))
        return out

    def _initialize(self, initial_state, parameters, start_time: float) -> None:
        values = self._assignments(initial_state, parameters)
        f = self._fmu
        self._call("fmi2SetupExperiment", f.setupExperiment, None, start_time)
        if values:
            self._call("fmi2SetReal", f.setReal, [self.vr[n] for n, _ in values], [v for _, v in values])
        self._call("fmi2EnterInitializationMode", f.enterInitializationMode)
        self._call("fmi2ExitInitializationMode", f.exitInitializationMode)
        self.t = float(start_time)
        self._call("fmi2GetReal", f.fmi2GetReal, f.component, self._vr_in, len(self._in), self._in)

    # ------------------------------------------------------------------ simulation
    def step(self, dt: float, rotor_cmd: Sequence[float] | np.ndarray,
             joint_effort: Sequence[float] | np.ndarray | None = None) -> None:
        """Hold the inputs for dt seconds and advance: rotor_cmd (2n,) N, joint_effort (k,)
        N·m or N (None keeps the previous efforts)."""
        self._put_inputs(rotor_cmd, joint_effort)
        if self._messages:
            self._messages.clear()
        f = self._fmu
        try:
            f.fmi2SetReal(f.component, self._vr_in, len(self._in), self._in)
            f.fmi2DoStep(f.component, self.t, dt, 1)
        except Exception as e:
            raise self._fail("fmi2DoStep", e) from None
        self.t += dt

    def _put_inputs(self, rotor_cmd, joint_effort) -> None:
        nr = self.n_rotors
        try:
            self._in_np[:nr] = rotor_cmd
            if joint_effort is not None and self.k:
                self._in_np[nr:] = joint_effort
        except ValueError:
            raise PlantError(f"{self.path.name}: inputs need {nr} rotor thrusts and {self.k} "
                             f"joint efforts, got shapes {np.shape(rotor_cmd)} and "
                             f"{np.shape(joint_effort)}") from None

    def set_inputs(self, rotor_cmd: Sequence[float] | np.ndarray,
                   joint_effort: Sequence[float] | np.ndarray | None = None) -> None:
        """Set the inputs without stepping (the calculated outputs, e.g. accelerations, follow)."""
        self._put_inputs(rotor_cmd, joint_effort)
        f = self._fmu
        self._call("fmi2SetReal", f.fmi2SetReal, f.component, self._vr_in, len(self._in), self._in)

    def state(self) -> PlantState:
        """All outputs now (one fmi2GetReal)."""
        f = self._fmu
        try:
            f.fmi2GetReal(f.component, self._vr_out, len(self._out), self._out)
        except Exception as e:
            raise self._fail("fmi2GetReal", e) from None
        o = self._out_np.copy()
        kw = {k: o[s] for k, s in self._out_slices.items() if k in _ARRAYS}
        return PlantState(t=self.t, kinetic_energy=float(o[self._out_slices["kinetic_energy"]][0]),
                          potential_energy=float(o[self._out_slices["potential_energy"]][0]), **kw)

    def read_outputs(self) -> np.ndarray:
        """All outputs now (one fmi2GetReal) as the raw buffer, without building a PlantState:
        a view that the next call overwrites; `output_slices[field]` indexes it (hot loops)."""
        f = self._fmu
        try:
            f.fmi2GetReal(f.component, self._vr_out, len(self._out), self._out)
        except Exception as e:
            raise self._fail("fmi2GetReal", e) from None
        return self._out_np

    @property
    def output_slices(self) -> dict[str, slice]:
        """PlantState field name → slice of `read_outputs()`."""
        return dict(self._out_slices)

    def fast_io(self, fields: Sequence[str]) -> FastIO:
        """Hot-loop access to this instance: a `FastIO` whose `step(dt, inputs)` sets every input,
        advances and reads back only the named PlantState `fields` (e.g. "p", "quat", "tool_position";
        not the energies) as one list of Python floats. See `FastIO`."""
        return FastIO(self, fields)

    def get(self, *names: str) -> np.ndarray:
        """Values of the named variables (any causality), shape (len(names),)."""
        try:
            vrs = [self.vr[n] for n in names]
        except KeyError as e:
            raise PlantError(f"no variable {e} in {self.path.name}") from None
        return np.array(self._call("fmi2GetReal", self._fmu.getReal, vrs))

    @property
    def fmu(self):
        """The underlying FMPy `FMU2Slave` (for FMI calls this class does not wrap)."""
        return self._fmu

    # ------------------------------------------------------------------ FMU state
    def get_fmu_state(self):
        """Snapshot of the complete FMU state (opaque); free it with free_fmu_state."""
        return self._call("fmi2GetFMUstate", self._fmu.getFMUstate)

    def set_fmu_state(self, snapshot) -> None:
        """Restore a snapshot taken with get_fmu_state (time included)."""
        from fmpy.fmi2 import fmi2LastSuccessfulTime

        self._call("fmi2SetFMUstate", self._fmu.setFMUstate, snapshot)
        self.t = float(self._call("fmi2GetRealStatus", self._fmu.getRealStatus,
                                  fmi2LastSuccessfulTime))
        self._call("fmi2GetReal", self._fmu.fmi2GetReal, self._fmu.component, self._vr_in,
                   len(self._in), self._in)

    def free_fmu_state(self, snapshot) -> None:
        self._call("fmi2FreeFMUstate", self._fmu.freeFMUstate, snapshot)

    def reset(self, initial_state: InitialState | Mapping | None = None,
              parameters: Mapping[str, float | Sequence[float]] | None = None, *,
              start_time: float = 0.0) -> None:
        """fmi2Reset back to the start values, then initialize again with the given values."""
        self._call("fmi2Reset", self._fmu.reset)
        self._initialize(initial_state, parameters, start_time)

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Terminate and free the instance, unload the library, delete the extracted files."""
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            try:
                fmu.terminate()
            except Exception:  # already in error: freeing is still allowed
                log.debug("fmi2Terminate failed during close", exc_info=True)
            fmu.freeInstance()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

    def __enter__(self) -> PlantSim:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


class FastIO:
    """step + read of a running PlantSim for loops that work on Python floats (amplan verify).

    `step(dt, inputs)`: fmi2SetReal of all inputs (a sequence of n_rotors + k floats: the rotor
    thrust commands, then the joint efforts), fmi2DoStep over dt, fmi2GetReal of the chosen
    outputs; returns them as a new list of floats, `slices[field]` indexes it. `read()`: the same
    outputs without stepping. The same FMI calls as PlantSim.step + read_outputs, made on the
    shared library's functions directly (ctypes, argument types set once, preallocated buffers)
    rather than through FMPy's per-call wrappers, and reading back only the outputs asked for:
    ~10 µs less per step, the FMU computes the same numbers. Failures raise PlantError with the
    FMU's log, as PlantSim's methods do.
    """

    def __init__(self, sim: PlantSim, fields: Sequence[str]):
        from fmpy.fmi1 import FMICallException

        self._sim = sim
        self._exc = FMICallException
        names: list[str] = []
        self.slices: dict[str, slice] = {}
        for fld in fields:
            if fld not in _ARRAYS:
                raise PlantError(f"FastIO: unknown output field {fld!r} (expected some of "
                                 f"{', '.join(_ARRAYS)})")
            n = sim._count(_ARRAYS[fld])
            self.slices[fld] = slice(len(names), len(names) + n)
            names += sim._names(_ARRAYS[fld], n)
        self._nin = len(sim._in)
        self._vr_out = (ctypes.c_uint * len(names))(*[sim.vr[n] for n in names])
        self._nout = len(names)
        self._out = (ctypes.c_double * len(names))()
        # fresh function objects from the library (dll[name], not FMPy's cached dll.name, whose
        # argtypes FMPy owns); fmi2Component is a void pointer, value buffers are passed as is
        dll = sim.fmu.dll
        vp, sz, st = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int
        self._set = dll["fmi2SetReal"]
        self._set.argtypes, self._set.restype = [vp, vp, sz, vp], st
        self._get = dll["fmi2GetReal"]
        self._get.argtypes, self._get.restype = [vp, vp, sz, vp], st
        self._do = dll["fmi2DoStep"]
        self._do.argtypes, self._do.restype = [vp, ctypes.c_double, ctypes.c_double, st], st

    def _component(self):
        fmu = self._sim._fmu
        if fmu is None:
            raise PlantError(f"{self._sim.path.name}: the FMU instance is closed")
        return fmu.component

    def _check(self, what: str, status: int) -> None:
        if status > 1:  # worse than fmi2Warning, as FMPy's wrappers check
            raise self._sim._fail(what, self._exc(function=what, status=status))

    def read(self) -> list[float]:
        """The chosen outputs now (one fmi2GetReal)."""
        sim = self._sim
        if sim._messages:
            sim._messages.clear()
        self._check("fmi2GetReal", self._get(self._component(), self._vr_out, self._nout, self._out))
        return self._out[:]

    def step(self, dt: float, inputs: Sequence[float]) -> list[float]:
        """Set all inputs, advance dt seconds, return the chosen outputs (see the class doc)."""
        sim = self._sim
        c = self._component()
        buf = sim._in
        try:
            buf[:] = inputs
        except (ValueError, TypeError):
            raise PlantError(f"{sim.path.name}: inputs need {sim.n_rotors} rotor thrusts and "
                             f"{sim.k} joint efforts ({self._nin} values), got "
                             f"{len(inputs)}") from None
        if sim._messages:
            sim._messages.clear()
        self._check("fmi2SetReal", self._set(c, sim._vr_in, self._nin, buf))
        self._check("fmi2DoStep", self._do(c, sim.t, dt, 1))
        sim.t += dt
        self._check("fmi2GetReal", self._get(c, self._vr_out, self._nout, self._out))
        return self._out[:]
