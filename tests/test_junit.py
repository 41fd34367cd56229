"""The JUnit report (`amplan plan --junit`) read the way CI servers read it.

Oracle: the schema the Jenkins xUnit plugin validates JUnit reports with (tests/data/
junit-jenkins.xsd, its source in the file), through lxml — not amplan's writer, not junitparser
(which accepts any attribute). On top of the schema, the counts a CI server shows are recounted
from the elements, and each kind of outcome must be the element a CI server tells apart:
`<failure>` for a mission that planned and failed (infeasible, verification), `<error>` for one
that crashed.

The batch is real: missions planned by `run_batch` in this process (OSQP, the FMU for the
verification), one of them crashing because its output folder is taken by a file.
"""
from __future__ import annotations

import re
import string
from datetime import datetime, timedelta

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lxml import etree

from amplan.batch import (BatchOptions, BatchResult, MissionOutcome, junit_xml, outcome_line,
                          run_batch, write_junit)
from amplan.mission import load_missions
from conftest import DATA, ROOT, short_move_mission, write_weak_shoulder_mission

SCHEMA = etree.XMLSchema(etree.parse(str(DATA / "junit-jenkins.xsd")))


def _validate(xml: bytes) -> etree._Element:
    doc = etree.fromstring(xml)
    if not SCHEMA.validate(doc):
        raise AssertionError("JUnit report rejected by the Jenkins schema:\n" +
                             "\n".join(str(e) for e in SCHEMA.error_log))
    return doc


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """Four real missions: ok, infeasible, verification failed, crashed."""
    tmp = tmp_path_factory.mktemp("junit")
    out = tmp / "out"
    ok = tmp / "ok.yaml"
    ok.write_text(short_move_mission("fine", 0.0))
    tight = tmp / "tight.yaml"   # flies, but no real vehicle tracks to a micrometre
    tight.write_text(short_move_mission("tight", 0.0)
                     + "verify: {tool_rms_m: 0.000001, tool_max_m: 0.000002}\n")
    crash = tmp / "crash.yaml"
    crash.write_text(short_move_mission("crash", 0.0))
    infeasible = write_weak_shoulder_mission(tmp)
    (out / "crash").mkdir(parents=True)
    (out / "crash" / "plan.mcap").mkdir()   # the atomic rename onto a folder fails: a crash
    missions = {p.stem: load_missions(p)[0] for p in (ok, crash, infeasible)}
    quick = BatchOptions(output=out, verify=False, plots=False, toppra=False)
    first = run_batch([missions["ok"], missions["weak_mission"], missions["crash"]], quick)
    second = run_batch(load_missions(tight), BatchOptions(output=out, plots=False, toppra=False))
    return {o.name: o for o in first.outcomes + second.outcomes}


def _report(outcomes: dict):
    """The report of the batch (each test writes its own), parsed and validated."""
    xml = junit_xml(list(outcomes.values()), 12.5)
    return outcomes, xml, _validate(xml)


def test_report_of_a_real_batch_is_valid_for_jenkins(batch):
    outcomes, _, doc = _report(batch)
    assert [o.status for o in outcomes.values()] == ["ok", "infeasible", "error", "ok"]
    assert outcomes["tight"].verify_passed is False
    assert doc.tag == "testsuites" and len(doc) == 1
    assert doc.get("name") == "amplan" and doc[0].get("name") == "amplan.plan"
    assert doc[0].get("skipped") == "0" and doc[0].get("hostname")
    stamp = datetime.fromisoformat(doc[0].get("timestamp"))    # UTC, whole seconds
    assert stamp.utcoffset() == timedelta(0) and stamp.microsecond == 0
    assert "." not in doc[0].get("timestamp")


def test_counts_are_the_elements(batch):
    """tests / failures / errors on testsuites and testsuite are the counts of the elements."""
    _, _, doc = _report(batch)
    suite = doc[0]
    for el in (doc, suite):
        assert int(el.get("tests")) == len(suite.findall("testcase")) == 4
        assert int(el.get("failures")) == len(suite.findall("testcase/failure")) == 2
        assert int(el.get("errors")) == len(suite.findall("testcase/error")) == 1
    assert float(suite.get("time")) == pytest.approx(12.5)


def test_each_outcome_is_the_element_a_ci_server_tells_apart(batch):
    outcomes, _, doc = _report(batch)
    cases = {tc.get("name"): tc for tc in doc.iter("testcase")}
    assert list(cases) == ["fine", "weak shoulder", "crash", "tight"]
    for name, tc in cases.items():
        o = outcomes[name]
        assert tc.get("classname") == f"amplan.{o.vehicle}"
        assert float(tc.get("time")) == pytest.approx(o.timings["wall_s"], abs=1e-3)
        (out,) = tc.findall("system-out")
        assert out.text == "\n".join([outcome_line(o)] + ([o.segment_table] if o.segment_table
                                                           else [])) + "\n"
    assert outcomes["fine"].segment_table in cases["fine"].find("system-out").text
    assert cases["fine"].find("failure") is None and cases["fine"].find("error") is None
    (crash,) = cases["crash"].findall("error")
    assert cases["crash"].find("failure") is None
    assert crash.get("type") == "error" and crash.get("message") == crash.text
    assert re.search(r"Error: ", crash.get("message")), crash.get("message")
    (inf,) = cases["weak shoulder"].findall("failure")
    assert inf.get("type") == "infeasible" and cases["weak shoulder"].find("error") is None
    assert "waypoint 'reach'" in inf.get("message") and "joint_torque" in inf.get("message")
    (ver,) = cases["tight"].findall("failure")
    assert ver.get("type") == "verify"
    assert re.search(r"tool_rms_m \d+\.\d{4} m > 0\.0000 m", ver.get("message")), ver.get("message")
    for el in (crash, inf, ver):
        assert el.text == el.get("message")


def test_write_junit_writes_the_same_bytes(batch, tmp_path):
    outcomes, xml, _ = _report(batch)

    result = BatchResult(tuple(outcomes.values()), 12.5, "in-process")
    path = write_junit(tmp_path / "sub" / "j.xml", result)
    got = path.read_bytes()
    strip = re.compile(rb'timestamp="[^"]*"')   # the only part that depends on the clock
    assert strip.sub(b"", got) == strip.sub(b"", xml)
    assert got.startswith(b'<?xml version="1.0" encoding="utf-8"?>\n')


def test_schema_is_not_vacuous():
    """The schema rejects what Jenkins rejects: a testcase without a name, an unknown
    attribute, a failure outside a testcase, counts missing on a testsuite."""
    good = b'<testsuites><testsuite name="s" tests="1" failures="0" errors="0">' \
           b'<testcase name="a" classname="c" time="1.5"/></testsuite></testsuites>'
    assert SCHEMA.validate(etree.fromstring(good))
    for bad in (good.replace(b' name="a"', b""), good.replace(b'time="1.5"', b'time="1.5" x="1"'),
                good.replace(b'<testcase', b'<failure/><testcase'),
                good.replace(b' failures="0"', b""), good.replace(b'tests="1"', b'tests="1" time="soon"')):
        assert not SCHEMA.validate(etree.fromstring(bad)), bad


def _outcome(name: str, status: str, verify: bool | None, message: str = "") -> MissionOutcome:
    return MissionOutcome(name, "n", "f.yaml", "quad", status, 0 if status == "ok" else 1,
                          verify_passed=verify, message="" if verify is False else message,
                          verify_message=message if verify is False else "",
                          timings={"wall_s": 0.25})


# what a YAML mission name can hold (printable text), markup characters and tab / newline often
_TEXT = st.text(alphabet=st.characters(whitelist_categories=("L", "M", "N", "P", "S", "Zs"))
                | st.sampled_from("<>&\"'\t\n"), min_size=1, max_size=40)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(_TEXT, st.sampled_from(["ok", "infeasible", "error", "verify"]), _TEXT),
                min_size=0, max_size=5))
def test_any_names_and_messages_give_a_valid_report(cases):
    """Mission names and messages with markup characters: valid XML for the schema, the same
    text read back, and the counts of each kind."""
    outs = [_outcome(n, "ok" if k == "verify" else k, False if k == "verify" else
                     (True if k == "ok" else None), msg) for n, k, msg in cases]
    doc = _validate(junit_xml(outs))
    cases_el = list(doc.iter("testcase"))
    assert [c.get("name") for c in cases_el] == [n for n, _, _ in cases]
    kinds = [k for _, k, _ in cases]
    assert int(doc.get("errors")) == kinds.count("error")
    assert int(doc.get("failures")) == kinds.count("infeasible") + kinds.count("verify")
    for el, (_, k, msg) in zip(cases_el, cases):
        kids = [c.tag for c in el if c.tag != "system-out"]
        assert kids == ({"ok": [], "error": ["error"]}.get(k, ["failure"])), (k, kids)
        if k != "ok":
            assert el[0].get("type") == k and el[0].text == el[0].get("message")
        if k in ("infeasible", "error"):
            assert el[0].get("message") == msg
        if k == "verify":
            assert el[0].get("message") == f"verification failed: {msg}"
    total = sum(float(c.get("time")) for c in cases_el)
    assert float(doc.get("time")) == pytest.approx(total, abs=1e-9)


def test_control_characters_in_a_message_still_give_a_valid_report():
    """A crashed mission's message is an exception's text, which may hold characters XML 1.0
    cannot represent at all (NUL, BEL, ESC from a terminal-coloured library message): they
    become U+FFFD, the rest of the text is kept, and the report still parses."""
    msg = "solver said \x1b[31mNaN\x1b[0m at\x00 step\x07 3"
    doc = _validate(junit_xml([_outcome("crash", "error", None, msg)]))
    el = next(doc.iter("error"))
    want = msg.replace("\x1b", "\ufffd").replace("\x00", "\ufffd").replace("\x07", "\ufffd")
    assert el.get("message") == want and el.text == want


def test_printable_names_survive_unchanged():
    name = string.printable.strip()
    doc = _validate(junit_xml([_outcome(name, "ok", None)]))
    assert doc[0][0].get("name") == name


def test_text_is_utf8_and_a_missing_wall_time_is_zero():
    """Non-ASCII names are written as UTF-8 (not character references); an outcome without a
    wall time (a mission that crashed before timing) counts 0 s; the suite's time is the sum
    of its cases unless the batch's wall time is given."""
    crashed = MissionOutcome("vol über Zürich", "n", "f.yaml", "quad", "error", 1,
                             message="RuntimeError: ü")
    xml = junit_xml([crashed, _outcome("b", "ok", True)])
    assert "vol über Zürich".encode("utf-8") in xml and b"&#" not in xml
    doc = _validate(xml)
    assert [c.get("time") for c in doc.iter("testcase")] == ["0.000", "0.250"]
    assert doc.get("time") == doc[0].get("time") == "0.250"
    assert _validate(junit_xml([crashed], wall_s=3.0)).get("time") == "3.000"


def test_a_failure_without_a_message_still_says_what_failed():
    outs = [MissionOutcome("a", "a", "f", "v", "infeasible", 1),
            MissionOutcome("b", "b", "f", "v", "error", 1),
            MissionOutcome("c", "c", "f", "v", "ok", 1, verify_passed=False)]
    doc = _validate(junit_xml(outs))
    got = [(tc[0].tag, tc[0].get("message")) for tc in doc.iter("testcase")]
    assert got == [("failure", "infeasible"), ("error", "error"),
                   ("failure", "verification failed: tolerance exceeded")]
