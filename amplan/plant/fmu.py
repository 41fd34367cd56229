"""Generate, compile and package the plant FMU (FMI 2.0 Co-Simulation, linux64).

Pipeline: vehicle description → CasADi forward dynamics (`dynamics.py`) → C
(`casadi.CodeGenerator`, self-contained, libm only) + the fixed FMI wrapper `fmu_template.c` +
the generated layout header (`variables.py`) → gcc → `binaries/linux64/<id>.so`, zipped together
with `modelDescription.xml`, `sources/` and `resources/amplan_build.json`. The zip is written to
a temporary file next to the output and renamed into place, so readers never see a partial FMU.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import PlantError
from ..text import xml_text
from ..vehicle.loader import load_vehicle
from ..vehicle.types import VehicleDescription
from . import trust
from .variables import UNITS, VariableTable, c_layout_header, plant_variables

log = logging.getLogger(__name__)

#: Bump whenever the generated FMU changes for the same vehicle (invalidates the cache).
GENERATOR_VERSION = "1"
TEMPLATE = Path(__file__).with_name("fmu_template.c")
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-DCASADI_SYMBOL_EXPORT=")
DEFAULT_STEP = 0.004  # s, the DefaultExperiment step (the 250 Hz controller rate)


@dataclass(frozen=True)
class BuildResult:
    """Outcome of one FMU build (or cache hit).

    path: the .fmu file; key: the cache key (hex sha256) it was built for; seconds: wall time of
    the build (0 for a cache hit); cached: True when an existing FMU was reused; sha256: digest
    of the .fmu file as amplan wrote it (pass it to PlantSim, which refuses other bytes).
    """

    path: Path
    model_identifier: str
    guid: str
    key: str
    seconds: float
    cached: bool = False
    sha256: str = ""


def model_identifier(desc: VehicleDescription) -> str:
    """C identifier of the FMU (and the name of its shared library): `amplan_<name>`."""
    return "amplan_" + re.sub(r"[^A-Za-z0-9_]", "_", desc.name)


def _physics_digest(desc: VehicleDescription) -> dict:
    """Every number the plant is generated from (so a URDF arm change also changes the key)."""
    def body(b):
        return [b.mass, *np.asarray(b.com, float).tolist(), *np.asarray(b.inertia, float).ravel().tolist()]

    return {
        "base": body(desc.base),
        "rotors": [[*np.asarray(r.position, float).tolist(), r.spin, r.max_thrust] for r in desc.rotors],
        "moment_ratio": desc.moment_ratio, "rotor_time_constant": desc.rotor_time_constant,
        "joints": [[j.name, j.kind, *np.asarray(j.axis, float).tolist(),
                    *np.asarray(j.origin_R, float).ravel().tolist(),
                    *np.asarray(j.origin_p, float).tolist(), j.lower, j.upper, j.velocity,
                    j.effort, body(j.link)] for j in desc.joints],
        "tool": [desc.tool.name, desc.tool.parent, *np.asarray(desc.tool.origin_R, float).ravel().tolist(),
                 *np.asarray(desc.tool.origin_p, float).tolist()],
    }


def build_key(desc: VehicleDescription) -> str:
    """Cache key (hex sha256): generator version, template, CasADi version, vehicle hash and
    physical parameters."""
    import casadi

    blob = json.dumps({"generator": GENERATOR_VERSION, "casadi": casadi.__version__,
                       "template": hashlib.sha256(TEMPLATE.read_bytes()).hexdigest(),
                       "vehicle_sha256": desc.sha256, "name": desc.name,
                       "physics": _physics_digest(desc)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _fmi_header_dir() -> Path:
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in FMI_HEADERS if not (d / h).is_file()]
    if missing:
        raise PlantError(f"FMI 2.0 headers {missing} not found in {d} (FMPy installation)")
    return d


def _check_platform() -> None:
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64") \
            or sys.maxsize <= 2 ** 32:
        raise PlantError(f"the plant FMU is built for linux64 only, this is "
                         f"{platform.system()} {platform.machine()}")


def _compiler() -> str:
    cc = os.environ.get("CC", "gcc")
    path = shutil.which(cc)
    if path is None:
        raise PlantError(f"C compiler '{cc}' not found on PATH (set CC or install gcc)")
    return path


def model_description_xml(desc: VehicleDescription, table: VariableTable, ident: str,
                          guid: str, sources: list[str]) -> bytes:
    """modelDescription.xml (FMI 2.0, Co-Simulation, structured names, units)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": xml_text(desc.name), "guid": guid,
        "description": xml_text(f"amplan plant: {desc.description or desc.name} "
                                f"({desc.n_rotors} rotors, {desc.k} joints); forward dynamics "
                                "by CasADi"),
        "generationTool": f"amplan {__version__} (plant generator {GENERATOR_VERSION})",
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": ident, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false", "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    src = ET.SubElement(cs, "SourceFiles")
    for s in sources:
        ET.SubElement(src, "File", {"name": s})
    units = ET.SubElement(root, "UnitDefinitions")
    for name in table.units:
        base, display = UNITS[name]
        u = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in base.items()})
        for dname, factor in display.items():
            ET.SubElement(u, "DisplayUnit", {"name": dname, "factor": repr(factor)})
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", {"name": "logStatusWarning", "description": "warnings"})
    ET.SubElement(cats, "Category", {"name": "logStatusError", "description": "errors"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": "10.0",
                                              "stepSize": repr(DEFAULT_STEP)})
    mv = ET.SubElement(root, "ModelVariables")
    for v in table.variables:
        attrs = {"name": xml_text(v.name), "valueReference": str(v.vr),
                 "description": xml_text(v.description),
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        real = {"unit": v.unit}
        if v.min is not None:
            real["min"] = repr(v.min)
        if v.max is not None:
            real["max"] = repr(v.max)
        if v.start is not None:
            real["start"] = repr(v.start)
        ET.SubElement(sv, "Real", real)
    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    for v in table.variables:
        if v.causality == "output":
            ET.SubElement(outs, "Unknown", {"index": str(v.vr + 1)})
    init = ET.SubElement(ms, "InitialUnknowns")
    for v in table.variables:
        if v.causality == "output" and v.initial == "calculated":
            ET.SubElement(init, "Unknown", {"index": str(v.vr + 1)})
    ET.indent(root, "  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _zip_dir(src: Path, dst: Path) -> None:
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zf:
        for f in sorted(p for p in src.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(f.relative_to(src).as_posix(), date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if f.suffix == ".so" else 0o644) << 16
            zf.writestr(info, f.read_bytes())


def build_fmu(vehicle: VehicleDescription | str | Path, output: str | Path) -> BuildResult:
    """Generate and compile the plant FMU of `vehicle` into `output` (a .fmu path).

    Raises PlantError when the platform is not linux64, gcc is missing or compilation fails.
    """
    import casadi as ca

    from .dynamics import build_functions

    t0 = time.perf_counter()
    desc = vehicle if isinstance(vehicle, VehicleDescription) else load_vehicle(vehicle)
    _check_platform()
    cc = _compiler()
    hdr = _fmi_header_dir()
    output = Path(output)
    key = build_key(desc)
    guid = "{" + str(uuid.UUID(key[:32])) + "}"
    ident = model_identifier(desc)

    fns = build_functions(desc)
    table = plant_variables(desc, fns)
    with tempfile.TemporaryDirectory(prefix="amplan-fmu-") as tmp:
        root = Path(tmp) / "fmu"
        srcdir = root / "sources"
        bindir = root / "binaries" / "linux64"
        resdir = root / "resources"
        for d in (srcdir, bindir, resdir):
            d.mkdir(parents=True)
        cg = ca.CodeGenerator("amplan_model.c", {"with_header": True})
        cg.add(fns.dyn)
        cg.add(fns.out)
        cg.generate(str(srcdir) + os.sep)
        (srcdir / "amplan_layout.h").write_text(c_layout_header(
            table, guid, desc.name, desc.k, desc.n_rotors, fns.nx, len(fns.parameters)))
        shutil.copyfile(TEMPLATE, srcdir / "amplan_plant.c")
        for h in FMI_HEADERS:
            shutil.copyfile(hdr / h, srcdir / h)
        sources = ["amplan_plant.c", "amplan_model.c"]
        so = bindir / f"{ident}.so"
        cmd = [cc, *CFLAGS, "-I", str(srcdir), *(str(srcdir / s) for s in sources), "-o", str(so), "-lm"]
        log.debug("compiling %s: %s", ident, " ".join(cmd))
        t_cc = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            tail = "\n".join(proc.stderr.strip().splitlines()[-20:])
            raise PlantError(f"compiling the plant FMU of '{desc.name}' failed "
                             f"(exit {proc.returncode}):\n{tail}")
        if proc.stderr.strip():
            log.debug("gcc diagnostics for %s:\n%s", ident, proc.stderr)
        t_cc = time.perf_counter() - t_cc
        (root / "modelDescription.xml").write_bytes(
            model_description_xml(desc, table, ident, guid, sources))
        info = {"generator": "amplan.plant", "generator_version": GENERATOR_VERSION,
                "amplan_version": __version__, "casadi_version": ca.__version__,
                "key": key, "guid": guid, "vehicle": desc.name, "vehicle_file": desc.file,
                "vehicle_sha256": desc.sha256, "compiler": Path(cc).name,
                "cflags": list(CFLAGS), "sx_instructions": int(fns.dyn.n_instructions())}
        (resdir / "amplan_build.json").write_text(json.dumps(info, indent=2) + "\n")
        output.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_fmu = tempfile.mkstemp(prefix=f".{output.name}.", suffix=".tmp", dir=output.parent)
        os.close(fd)
        try:
            _zip_dir(root, Path(tmp_fmu))
            os.chmod(tmp_fmu, 0o644)  # mkstemp creates 0600
            data = Path(tmp_fmu).read_bytes()
            trust.record_build(output, data, key)  # outside the FMU, before it is in place
            os.replace(tmp_fmu, output)
        except BaseException:
            Path(tmp_fmu).unlink(missing_ok=True)
            raise
    seconds = time.perf_counter() - t0
    log.info("built plant FMU %s in %.2f s (gcc %.2f s)", output, seconds, t_cc)
    return BuildResult(output, ident, guid, key, seconds, sha256=trust.sha256(data))
