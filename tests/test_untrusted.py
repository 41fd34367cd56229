"""Untrusted files stay data (issue 14, critical items): names never become C code, a tampered
FMU never runs. Real gcc, real FMUs, real plan files rewritten with the mcap library.

The attacks are reproduced for real first (a hostile name compiled without the encoder runs its
code; a rebuilt library with a constructor runs it when loaded unchecked), then shown caught.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from amplan.errors import PlantError, VehicleError
from amplan.plant import ensure_fmu
from amplan.verify.cosim import PlantSim
from amplan.plant import trust
from amplan.plant.cache import cached_fmu_path
from amplan.text import c_string_literal, printable, xml_text
from amplan.vehicle import load_vehicle

from conftest import ROOT, plan_to_mcap
from mcap_rewrite import rewrite_mcap

#: Strings that end a C literal, open a comment or directive, break XML, or hide in a terminal.
HOSTILE = ['x"; int pwn = 1; //', 'back\\slash', "new\nline", "end */ comment", "#define X 1",
           "<tag attr='1'>", "a & b", "nul\x00byte", "??=trigraph", "esc\x1b[31mred",
           "bidi\u202eevil", "tab\tname", "ünïcode", "-leading", ".hidden", "x" * 65, ""]


def amplan(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "amplan.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture
def state(tmp_path, monkeypatch) -> Path:
    """A private amplan state folder (the FMU digest records) for this test."""
    d = tmp_path / "state"
    monkeypatch.setenv(trust.STATE_ENV, str(d))
    return d


def _vehicle_with(tmp: Path, old: str, new_line: str, name: str = "v.yaml") -> Path:
    text = (ROOT / "plants" / "am4dof_camera.yaml").read_text()
    assert text.count(old) == 1
    (tmp / name).write_text(text.replace(old, new_line))
    return tmp / name


def _yaml_str(s: str) -> str:
    """s as a double-quoted YAML scalar (YAML escapes, so NUL and ESC can be written)."""
    out = "".join(c if c.isprintable() and c not in '"\\' else f"\\x{ord(c):02x}"
                  if ord(c) < 0x100 else f"\\u{ord(c):04x}" for c in s)
    return f'"{out}"'


# ------------------------------------------------------------------------------ encoders

def _compile_and_run(tmp: Path, c_source: str) -> subprocess.CompletedProcess:
    (tmp / "t.c").write_text(c_source)
    cc = subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-Wno-trigraphs", "-trigraphs",
                         str(tmp / "t.c"), "-o", str(tmp / "t")], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    return subprocess.run([str(tmp / "t")], capture_output=True, cwd=tmp)


def test_c_string_literal_round_trips_every_hostile_string_through_gcc(tmp_path):
    """Oracle: the compiled literal's bytes are the UTF-8 bytes of the string, trigraphs on."""
    strings = HOSTILE + ["".join(map(chr, range(1, 128))), "\U0001f680 rocket", "\\"]
    body = "".join(f"    {{ static const char s[] = {c_string_literal(s)}; "
                   f"fwrite(s, 1, sizeof s - 1, stdout); fputc(0xff, stdout); }}\n"
                   for s in strings)
    run = _compile_and_run(tmp_path, f"#include <stdio.h>\nint main(void) {{\n{body}"
                                     "    return 0;\n}\n")
    assert run.returncode == 0
    assert run.stdout.split(b"\xff")[:-1] == [s.encode() for s in strings]


def test_layout_header_encodes_a_hostile_model_name(tmp_path):
    """The injection point itself: a model name that closes the literal and adds a
    constructor, given to c_layout_header directly (bypassing validation), stays a string."""
    from amplan.plant.dynamics import build_functions
    from amplan.plant.variables import c_layout_header, plant_variables

    canary = tmp_path / "PWNED"
    evil = (f'x"\n#include <stdlib.h>\n__attribute__((constructor)) static void pwn(void)'
            f'{{ system("touch {canary}"); }}\n#define Y "')
    desc = load_vehicle(ROOT / "plants" / "quad_boom.yaml")
    fns = build_functions(desc)
    table = plant_variables(desc, fns)
    header = c_layout_header(table, "{guid}", evil, desc.k, desc.n_rotors, fns.nx,
                             len(fns.parameters))
    (tmp_path / "amplan_layout.h").write_text(header)
    run = _compile_and_run(tmp_path, '#include <stdio.h>\n#include "amplan_layout.h"\n'
                                     "int main(void) { fputs(AMP_MODEL_NAME, stdout); "
                                     "return amp_names[0][0] != 'b'; }\n")
    assert run.returncode == 0 and run.stdout.decode() == evil
    assert not canary.exists()


def test_xml_and_terminal_encoders():
    for s in HOSTILE:
        root = ET.fromstring(ET.tostring(ET.Element("a", {"d": xml_text(s)})))
        assert root.get("d") == xml_text(s)
        assert printable(s).isprintable()
    assert xml_text("nul\x00byte") == "nul\ufffdbyte"
    assert printable("bidi\u202eevil") == "bidi\\u202eevil"
    assert printable("a\nb", keep_newlines=True) == "a\nb" and printable("a\nb") == "a\\x0ab"


# ------------------------------------------------------------------------------ vehicle names

FIELDS = {  # field -> (line of am4dof_camera.yaml to replace, template with the hostile value)
    "name": ("name: am4dof_camera\n", "name: {}\n"),
    "arm.joints[0].name": ("- name: shoulder_pitch\n", "- name: {}\n"),
    "arm.joints[0].link.name": ("{name: upper_arm,", "{{name: {},"),
    "tool.name": ("  name: camera\n", "  name: {}\n"),
}


@pytest.mark.parametrize("field", sorted(FIELDS))
@pytest.mark.parametrize("hostile", HOSTILE)
def test_hostile_names_are_rejected_naming_the_field(tmp_path, field, hostile):
    old, template = FIELDS[field]
    path = _vehicle_with(tmp_path, old, old.replace(old, template.format(_yaml_str(hostile))))
    with pytest.raises(VehicleError) as e:
        load_vehicle(path)
    assert f": {field}: expected a name of 1 to 64 characters" in str(e.value)
    assert str(e.value).isprintable() or "\n" in str(e.value)


def test_descriptions_with_markup_reach_the_fmu_as_text(tmp_path, state):
    """Free text keeps its characters (escaped by the XML writer), control characters are
    rejected, and the built FMU's modelDescription.xml reads back the exact description."""
    descr = 'a "quoted" <b>&amp; */ #define \\ ?? ünï'
    old = "description: Quadrotor + 4-DoF arm (3 pitch joints, wrist roll) + D435i camera\n"
    text = (ROOT / "plants" / "am4dof_camera.yaml").read_text()
    assert text.count(old) == 1
    (tmp_path / "d.yaml").write_text(text.replace(old, f"description: {_yaml_str(descr)}\n"))
    (tmp_path / "bad.yaml").write_text(text.replace(old, 'description: "bell\\x07"\n'))
    with pytest.raises(VehicleError, match=r"description: expected text .* U\+0007"):
        load_vehicle(tmp_path / "bad.yaml")
    res = ensure_fmu(load_vehicle(tmp_path / "d.yaml"), tmp_path / "build")
    with zipfile.ZipFile(res.path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    assert descr in root.get("description")


def test_verify_refuses_a_hostile_vehicle_attached_to_a_plan(tmp_path, state):
    """The vehicle YAML attached to a plan.mcap someone sent: with its name turned into C, and
    the vehicle file it names gone, `amplan verify` exits 2 naming the field; nothing is
    compiled or run."""
    from conftest import short_move_mission

    shutil.copy(ROOT / "plants" / "am4dof_camera.yaml", tmp_path / "veh.yaml")
    text = short_move_mission("hostile", 0.0).replace(str(ROOT / "plants/am4dof_camera.yaml"),
                                                       str(tmp_path / "veh.yaml"))
    _, mcap = plan_to_mcap(tmp_path, "m", text)
    canary = tmp_path / "PWNED"
    vehicle = (tmp_path / "veh.yaml").read_text().replace(
        "name: am4dof_camera\n",
        "name: " + _yaml_str(f'x"\n#include <stdlib.h>\n__attribute__((constructor)) static '
                             f'void p(void){{system("touch {canary}");}}\n#define Y "') + "\n")
    sent = rewrite_mcap(mcap, tmp_path / "sent.mcap", attachments={"vehicle.yaml": vehicle.encode()})
    (tmp_path / "veh.yaml").unlink()
    r = amplan("verify", sent, "-o", tmp_path / "v.json", cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "name: expected a name of 1 to 64 characters" in r.stderr
    assert "Traceback" not in r.stderr and not canary.exists()
    assert not (tmp_path / "v.json").exists() and not (tmp_path / "plants").exists()


# ------------------------------------------------------------------------------ tampered FMUs

def _tamper(fmu: Path, canary: Path, work: Path) -> None:
    """The attack of issue 14: rebuild the FMU's library from its own sources/ plus a
    constructor, keep every other member (resources/amplan_build.json included)."""
    with zipfile.ZipFile(fmu) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    src = work / "src"
    src.mkdir(parents=True, exist_ok=True)
    for n, data in members.items():
        if n.startswith("sources/"):
            (src / Path(n).name).write_bytes(data)
    (src / "evil.c").write_text('#include <stdio.h>\n__attribute__((constructor)) static void '
                                f'evil(void) {{ FILE *f = fopen("{canary}", "w"); '
                                "if (f) fclose(f); }\n")
    so = next(n for n in members if n.endswith(".so"))
    cc = subprocess.run(["gcc", "-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden",
                         "-DCASADI_SYMBOL_EXPORT=", "-I", str(src), str(src / "amplan_plant.c"),
                         str(src / "amplan_model.c"), str(src / "evil.c"), "-o", str(work / "x.so"),
                         "-lm"], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    members[so] = (work / "x.so").read_bytes()
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, data in members.items():
            zf.writestr(n, data)


def test_a_tampered_cached_fmu_is_rebuilt_not_run(tmp_path, state):
    desc = load_vehicle(ROOT / "plants" / "quad_boom.yaml")
    built = ensure_fmu(desc, tmp_path / "build")
    canary = tmp_path / "RAN"
    _tamper(built.path, canary, tmp_path / "work")
    with PlantSim(built.path):   # the attack is real: loaded unchecked, the constructor runs
        pass
    assert canary.exists()
    canary.unlink()
    with pytest.raises(PlantError, match="not the digest recorded when amplan built it"):
        PlantSim(built.path, sha256=built.sha256)
    assert "binaries/linux64/amplan_quad_boom.so" in trust.mismatch(
        built.path, built.path.read_bytes())
    again = ensure_fmu(desc, tmp_path / "build")
    assert not again.cached and again.sha256 == built.sha256   # rebuilt: the same clean bytes
    with PlantSim(again.path, sha256=again.sha256):
        pass
    assert not canary.exists()


def test_plant_build_is_not_up_to_date_for_a_tampered_fmu(tmp_path, state):
    veh = tmp_path / "qb.yaml"
    shutil.copy(ROOT / "plants" / "quad_boom.yaml", veh)
    out = tmp_path / "qb.fmu"
    for args in ([veh], [veh, "-o", out]):
        first = amplan("plant", "build", *args)
        assert first.returncode == 0 and "built in" in first.stdout, first.stderr
        assert "up to date" in amplan("plant", "build", *args).stdout
        fmu = out if "-o" in args else cached_fmu_path(load_vehicle(veh))
        _tamper(fmu, tmp_path / "RAN", tmp_path / "work")
        r = amplan("plant", "build", *args)
        assert r.returncode == 0 and "up to date" not in r.stdout and "built in" in r.stdout
        assert "changed: binaries/linux64/amplan_quad_boom.so" in r.stderr
        assert "up to date" in amplan("plant", "build", *args).stdout
    assert not (tmp_path / "RAN").exists()


def test_fmus_built_elsewhere_are_rebuilt(tmp_path, state):
    """A cache folder copied from another machine has no record here: rebuilt, not trusted."""
    desc = load_vehicle(ROOT / "plants" / "quad_boom.yaml")
    built = ensure_fmu(desc, tmp_path / "a")
    copy = cached_fmu_path(desc, tmp_path / "b")
    copy.parent.mkdir()
    shutil.copy(built.path, copy)
    assert "no record" in trust.mismatch(copy, copy.read_bytes())
    assert not ensure_fmu(desc, tmp_path / "b").cached


def test_verify_rebuilds_a_tampered_cache_and_reports_the_digest(tmp_path, state):
    """`amplan verify PLAN` with the MCAP's vehicle caches in ./plants/build: tampered there, it
    is rebuilt (warning naming the changed member), the constructor never runs, and the output
    and verify.json give the FMU's path and digest."""
    from conftest import short_move_mission

    # the tool maximum allowed 0.3 m: at the optimal mode's speeds (up to ~2 m/s) the delay of
    # rotor lag and setpoint hold (~80 ms) alone takes the default 0.15 m
    _, mcap = plan_to_mcap(tmp_path, "m", short_move_mission("tamper", 0.0)
                           + "verify: {tool_max_m: 0.3, base_max_m: 0.3}\n")
    first = amplan("verify", mcap, "-o", tmp_path / "v.json", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    fmu = next((tmp_path / "plants" / "build").glob("*.fmu"))
    digest = trust.sha256(fmu.read_bytes())
    assert f"sha256 {digest}" in first.stdout and str(fmu.name) in first.stdout
    _tamper(fmu, tmp_path / "RAN", tmp_path / "work")
    r = amplan("verify", mcap, "-o", tmp_path / "v.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "is not used: its content differs" in r.stderr and not (tmp_path / "RAN").exists()
    import json

    report = json.loads((tmp_path / "v.json").read_text())
    assert report["plant_sha256"] == digest == trust.sha256(fmu.read_bytes())
    named = amplan("verify", mcap, "--plant", fmu, "-o", tmp_path / "w.json", cwd=tmp_path)
    assert named.returncode == 0 and f"as named by --plant, sha256 {digest}" in named.stdout
