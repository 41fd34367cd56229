"""`amplan compare`'s rules one by one, on summaries written here (the README's rules are the
oracle): what is a regression, an improvement or a note, with which detail, and the table."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from amplan.errors import InputError
from amplan.report.compare import (IMPROVEMENT, NOTE, REGRESSION, MissionRun, comparison_table,
                                   compare_dirs, compare_runs, read_runs)


def summary(status="ok", total=10.0, move=8.0, segments=None, infeasible=None) -> dict:
    d = {"schema": "amplan.summary/1", "status": status, "total_duration_s": total,
         "move_duration_s": move,
         "segments": segments if segments is not None else [
             {"name": "a", "duration_s": 4.0, "margins": {"tilt": 0.5, "corridor": None}},
             {"name": "b", "duration_s": 4.0, "margins": {"tilt": 0.02}}]}
    if infeasible:
        d["infeasible"] = infeasible
    return d


def verify(passed=True, rms=0.01, mx=0.03, base=0.008, failures=()) -> dict:
    return {"schema": "amplan.verify/1", "passed": passed, "tool_rms_m": rms, "tool_max_m": mx,
            "base_rms_m": base, "failures": list(failures)}


def run(name="m", s=None, v=None) -> dict:
    return {name: MissionRun(name, Path(name), s if s is not None else summary(), v)}


def changes(base, new, **kw):
    return [(c.mission, c.metric, c.kind, c.detail)
            for c in compare_runs(base, new, **kw).changes]


def test_identical_runs_have_no_changes():
    assert changes(run(v=verify()), run(v=verify())) == []


@pytest.mark.parametrize("b, n, kind, detail", [
    (10.0, 10.3, REGRESSION, "+3.0% (> 2.0%)"),
    (10.0, 9.7, IMPROVEMENT, "-3.0%"),
    (10.0, 10.2, None, None),                    # exactly rtol: within
    (10.0, 10.2 + 2e-6, REGRESSION, "+2.0% (> 2.0%)"),
    (0.0, 0.0, None, None),
    (0.0, 1e-7, None, None),                     # below atol
    (0.0, 1e-3, REGRESSION, "new > 0 (> 2.0%)"),
])
def test_durations_grow_beyond_rtol_plus_atol(b, n, kind, detail):
    got = changes(run(s=summary(total=b)), run(s=summary(total=n)))
    assert got == ([("m", "total_duration_s", kind, detail)] if kind else [])


def test_non_numbers_are_not_compared():
    for bad in (None, "10", True, math.inf, math.nan):
        assert changes(run(s=summary(total=10.0)), run(s=summary(total=bad))) == []
        assert changes(run(s=summary(total=bad)), run(s=summary(total=10.0))) == []


def test_rtol_and_atol_are_the_callers():
    b, n = run(s=summary(total=10.0)), run(s=summary(total=10.4))
    assert changes(b, n, rtol=0.05) == []
    assert changes(b, n, rtol=0.01)[0][3] == "+4.0% (> 1.0%)"
    assert changes(b, n, rtol=0.0, atol=0.5) == []
    for rtol, atol in ((-0.1, 0.0), (0.0, -1.0), (math.nan, 0.0)):
        with pytest.raises(InputError, match=r"--rtol/--atol: expected ≥ 0"):
            compare_runs(b, n, rtol=rtol, atol=atol)


def test_margins():
    segs = lambda t: [{"name": "a", "duration_s": 4.0, "margins": {"tilt": t}}]  # noqa: E731
    assert changes(run(s=summary(segments=segs(0.5))), run(s=summary(segments=segs(0.45)))) == [
        ("m", "segment a margin tilt", REGRESSION, "dropped by 0.050 (> 0.02)")]
    assert changes(run(s=summary(segments=segs(0.5))), run(s=summary(segments=segs(0.48)))) == []
    assert changes(run(s=summary(segments=segs(0.01))), run(s=summary(segments=segs(-0.001)))) == [
        ("m", "segment a margin tilt", REGRESSION, "margin now negative (violated)")]
    # already negative in the baseline: only a drop counts; a rise is no change
    assert changes(run(s=summary(segments=segs(-0.01))), run(s=summary(segments=segs(-0.02)))) == []
    assert changes(run(s=summary(segments=segs(0.1))), run(s=summary(segments=segs(0.9)))) == []
    assert changes(run(s=summary(segments=segs(None))), run(s=summary(segments=segs(0.1)))) == []


def test_status_changes():
    bad = summary("infeasible", infeasible={"waypoint": "w2", "constraint": "tilt",
                                            "detail": "too steep"})
    assert changes(run(), run(s=bad)) == [
        ("m", "status", REGRESSION, "waypoint 'w2': tilt: too steep")]
    assert changes(run(), run(s=summary("infeasible"))) == [("m", "status", REGRESSION, "")]
    assert changes(run(s=bad), run()) == [("m", "status", IMPROVEMENT, "now feasible")]
    assert changes(run(s=bad), run(s=summary("error"))) == [("m", "status", NOTE, "")]
    # not both ok: durations are not compared, segments still are
    assert changes(run(s=bad), run(s=summary("infeasible", total=99.0))) == []


def test_segments_added_and_removed_are_notes():
    one = summary(segments=[{"name": "a", "duration_s": 4.0, "margins": {}}])
    two = summary(segments=[{"name": "a", "duration_s": 4.0, "margins": {}},
                            {"name": "c", "duration_s": 1.0}, "junk"])
    assert changes(run(s=one), run(s=two)) == [("m", "segment c", NOTE, "segment added")]
    assert changes(run(s=two), run(s=one)) == [("m", "segment c", NOTE, "segment removed")]
    slow = summary(segments=[{"name": "a", "duration_s": 5.0}])
    assert changes(run(s=one), run(s=slow)) == [
        ("m", "segment a duration_s", REGRESSION, "+25.0% (> 2.0%)")]


def test_verification():
    assert changes(run(v=verify()), run(v=verify(False, failures=["tool_rms_m 0.1 m > 0.05 m"]))) \
        == [("m", "verify passed", REGRESSION, "tool_rms_m 0.1 m > 0.05 m")]
    assert changes(run(v=verify()), run(v=verify(False))) == [
        ("m", "verify passed", REGRESSION, "failed")]
    assert changes(run(v=verify(False)), run(v=verify())) == [
        ("m", "verify passed", IMPROVEMENT, "now passes")]
    for key, kw in (("tool_rms_m", {"rms": 0.02}), ("tool_max_m", {"mx": 0.06}),
                    ("base_rms_m", {"base": 0.016})):
        assert changes(run(v=verify()), run(v=verify(**kw))) == [
            ("m", f"verify {key}", REGRESSION, "+100.0% (> 2.0%)")]
        assert changes(run(v=verify(**kw)), run(v=verify())) == [
            ("m", f"verify {key}", IMPROVEMENT, "-50.0%")]
    assert changes(run(v=verify()), run()) == [
        ("m", "verify.json", NOTE, "not verified in the new run")]
    assert changes(run(), run(v=verify())) == [
        ("m", "verify.json", NOTE, "not verified in the baseline")]


def test_missions_missing_and_new():
    base = {**run("a"), **run("b")}
    new = {**run("b"), **run("c", s=summary("infeasible"))}
    cmp = compare_runs(base, new, baseline_dir=Path("B"), new_dir=Path("N"))
    assert cmp.missions == ("a", "b", "c")
    assert [(c.mission, c.metric, c.baseline, c.new, c.kind, c.detail) for c in cmp.changes] == [
        ("a", "mission", "present", "missing", REGRESSION, "no summary.json in the new run"),
        ("c", "mission", "missing", "present", NOTE, "new mission (infeasible)")]
    assert [c.mission for c in cmp.regressions] == ["a"] and cmp.improvements == ()
    assert (cmp.baseline, cmp.new, cmp.rtol, cmp.atol) == (Path("B"), Path("N"), 0.02, 1e-6)


def test_table():
    base = {**run("alpha", s=summary(total=10.0)), **run("b", s=summary(total=10.0)),
            **run("z", s=summary(total=10.0))}
    new = {**run("alpha", s=summary(total=11.0)), **run("b", s=summary(total=9.0)),
           **run("z", s=summary(total=10.0))}
    text = comparison_table(compare_runs(base, new, baseline_dir=Path("B"), new_dir=Path("N")))
    lines = text.splitlines()
    assert lines[0] == "compare B → N (rtol 0.02)"
    assert lines[1].split() == ["mission", "metric", "baseline", "new", "verdict", "detail"]
    assert lines[2].split() == ["alpha", "total_duration_s", "10", "11", "regression", "+10.0%",
                                "(>", "2.0%)"]
    assert lines[3].split() == ["b", "total_duration_s", "10", "9", "improvement", "-10.0%"]
    # columns line up: the metric starts where the header's does
    assert lines[2].index("total_duration_s") == lines[1].index("metric")
    assert lines[2].index("regression") == lines[3].index("improvement") == lines[1].index("verdict")
    assert lines[-2] == "3 missions: 1 with regressions (alpha), 1 with improvements, 1 unchanged"
    assert lines[-1] == "REGRESSION"
    same = comparison_table(compare_runs(run(), run()))
    assert same.splitlines()[1:] == ["no differences beyond the tolerance",
                                     "1 missions: 0 with regressions, 0 with improvements, 1 unchanged",
                                     "OK"]
    note = comparison_table(compare_runs(run(s=summary(status=None)), run()))
    row = note.splitlines()[2].split()
    assert row[:5] == ["m", "status", "-", "ok", "improvement"]   # None prints as '-'
    assert note.splitlines()[-2].endswith("1 with improvements, 0 unchanged")


def test_values_print_with_four_significant_digits():
    text = comparison_table(compare_runs(run(v=verify(rms=0.0123456)), run(v=verify(rms=0.5))))
    row = next(ln for ln in text.splitlines() if "verify tool_rms_m" in ln).split()
    assert row[3:5] == ["0.01235", "0.5"]


def _write(folder: Path, name: str, doc) -> None:
    (folder / name).mkdir(parents=True, exist_ok=True)
    (folder / name / "summary.json").write_text(doc if isinstance(doc, str) else json.dumps(doc))


def test_reading_folders(tmp_path):
    _write(tmp_path / "b", "m", summary())
    (tmp_path / "b" / "m" / "verify.json").write_text(json.dumps(verify()))
    (tmp_path / "b" / "stray.txt").write_text("x")
    (tmp_path / "b" / "empty").mkdir()
    runs = read_runs(tmp_path / "b")
    assert list(runs) == ["m"] and runs["m"].verify["tool_rms_m"] == 0.01
    assert runs["m"].folder == tmp_path / "b" / "m" and runs["m"].summary["status"] == "ok"
    with pytest.raises(InputError, match="no such folder"):
        read_runs(tmp_path / "nowhere")
    with pytest.raises(InputError, match="found a file"):
        read_runs(tmp_path / "b" / "stray.txt")
    with pytest.raises(InputError, match=r"expected <mission>/summary.json files .* found none"):
        read_runs(tmp_path / "b" / "empty")


def test_every_unreadable_file_is_listed(tmp_path):
    _write(tmp_path / "x", "bad_json", "{")
    _write(tmp_path / "x", "list", "[1]")
    _write(tmp_path / "x", "other", {"schema": "amplan.other/1"})
    _write(tmp_path / "x", "good", summary())
    (tmp_path / "x" / "good" / "verify.json").write_text(json.dumps({"schema": "nope"}))
    (tmp_path / "x" / "binary").mkdir()
    (tmp_path / "x" / "binary" / "summary.json").write_bytes(b"\xff\xfe{")
    with pytest.raises(InputError) as ei:
        read_runs(tmp_path / "x")
    msg = str(ei.value)
    probs = ei.value.problems
    assert len(probs) == 5, msg
    assert "bad_json/summary.json" in msg and "invalid JSON" in msg
    assert "list/summary.json" in msg and "'list'" in msg
    assert "schema: expected 'amplan.summary/1', found 'amplan.other/1'" in msg
    assert "verify.json" in msg and "expected 'amplan.verify/1', found 'nope'" in msg
    bad = next(p for p in probs if "bad_json" in p.file)
    assert bad.line == 1
    # both folders' problems at once
    with pytest.raises(InputError) as ei:
        compare_dirs(tmp_path / "x", tmp_path / "missing")
    assert "invalid JSON" in str(ei.value) and "no such folder" in str(ei.value)


def test_compare_dirs_reads_and_compares(tmp_path):
    _write(tmp_path / "b", "m", summary(total=10.0))
    _write(tmp_path / "n", "m", summary(total=12.0))
    cmp = compare_dirs(tmp_path / "b", tmp_path / "n", rtol=0.1, atol=0.0)
    assert (cmp.baseline, cmp.new, cmp.rtol, cmp.atol) == (tmp_path / "b", tmp_path / "n", 0.1, 0.0)
    assert [(c.metric, c.kind) for c in cmp.changes] == [("total_duration_s", REGRESSION)]


def _full(base, new):
    return [(c.metric, c.baseline, c.new, c.kind, c.detail)
            for c in compare_runs(base, new).changes]


def test_notes_carry_what_was_there_before_and_now():
    """The table's baseline / new columns of every kind of note and of the verdict changes."""
    one = summary(segments=[{"name": "a", "duration_s": 4.0}])
    two = summary(segments=[{"name": "a", "duration_s": 4.0}, {"name": "c", "duration_s": 1.0}])
    assert _full(run(s=two), run(s=one)) == [
        ("segment c", "present", "missing", NOTE, "segment removed")]
    assert _full(run(s=one), run(s=two)) == [
        ("segment c", "missing", "present", NOTE, "segment added")]
    assert _full(run(v=verify()), run()) == [
        ("verify.json", "present", "missing", NOTE, "not verified in the new run")]
    assert _full(run(), run(v=verify())) == [
        ("verify.json", "missing", "present", NOTE, "not verified in the baseline")]
    assert _full(run(v=verify()), run(v=verify(False, failures=["x 1 m > 0.5 m", "y"]))) == [
        ("verify passed", True, False, REGRESSION, "x 1 m > 0.5 m; y")]
    assert _full(run(v=verify(False)), run(v=verify())) == [
        ("verify passed", False, True, IMPROVEMENT, "now passes")]
    assert _full(run(s=summary(total=10.0)), run(s=summary(total=11.0))) == [
        ("total_duration_s", 10.0, 11.0, REGRESSION, "+10.0% (> 2.0%)")]


def test_segments_are_compared_one_by_one():
    """A segment missing from the new run does not stop the comparison of the next ones; no
    segment list at all is no segment; added/removed segments are noted only between two
    feasible runs."""
    base = summary(segments=[{"name": "a", "duration_s": 4.0}, {"name": "b", "duration_s": 4.0}])
    new = summary(segments=[{"name": "b", "duration_s": 5.0}])
    assert [(m, k) for m, _, _, k, _ in _full(run(s=base), run(s=new))] == [
        ("segment a", NOTE), ("segment b duration_s", REGRESSION)]
    bare = {k: v for k, v in summary().items() if k != "segments"}
    assert _full(run(s=bare), run(s=bare)) == []
    assert sorted(m for m, *_ in _full(run(s=bare), run(s=summary()))) == ["segment a", "segment b"]
    infeasible = dict(new, status="infeasible")
    assert [m for m, *_ in _full(run(s=base), run(s=infeasible))] == ["status",
                                                                      "segment b duration_s"]


def test_every_wrongly_typed_field_is_one_problem(tmp_path):
    """The schema check names each field compare reads that has the wrong type, what it
    expects and what it found (JSON-encoded, cut to 40 characters; NaN and infinities as
    Python writes them), one Problem per field, at the file, without a line."""
    s = {"schema": "amplan.summary/1", "status": "a" * 50, "total_duration_s": "12",
         "move_duration_s": math.nan,
         "segments": [5, {"name": 3, "duration_s": True,
                          "margins": {"tilt": "x", "rate": 0.3, "body": None}},
                      {"name": "b", "margins": [1]}, {"name": "c"}]}
    v = {"schema": "amplan.verify/1", "passed": "yes", "tool_rms_m": None,
         "tool_max_m": math.inf, "base_rms_m": 1, "failures": "none"}
    _write(tmp_path / "x", "m", s)
    (tmp_path / "x" / "m" / "verify.json").write_text(json.dumps(v))
    s2 = dict(summary(), segments="all")
    _write(tmp_path / "x", "n", s2)
    with pytest.raises(InputError) as ei:
        read_runs(tmp_path / "x")
    got = [(Path(p.file).relative_to(tmp_path / "x").as_posix(), p.line, p.field, p.expected,
            p.found) for p in ei.value.problems]
    S, V, N = "m/summary.json", "m/verify.json", "n/summary.json"
    num = "a finite number (s) or null"
    assert got == [
        (S, None, "status", "'ok' or 'infeasible'", '"' + "a" * 36 + "..."),
        (S, None, "total_duration_s", num, '"12"'),
        (S, None, "move_duration_s", num, "nan"),
        (S, None, "segments[0]", "a segment object", "5"),
        (S, None, "segments[1].name", "a string", "3"),
        (S, None, "segments[1].duration_s", num, "true"),
        (S, None, "segments[1].margins.tilt", "a finite number or null", '"x"'),
        (S, None, "segments[2].margins", "an object of margins", "[1]"),
        (V, None, "passed", "true or false", '"yes"'),
        (V, None, "tool_rms_m", "a finite number (m)", "null"),
        (V, None, "tool_max_m", "a finite number (m)", "inf"),
        (V, None, "failures", "a list", '"none"'),
        (N, None, "segments", "a list of segments", '"all"')]
    # a 40-character value is shown whole
    _write(tmp_path / "y", "m", dict(summary(), status="b" * 38))
    with pytest.raises(InputError) as ei:
        read_runs(tmp_path / "y")
    assert [p.found for p in ei.value.problems] == ['"' + "b" * 38 + '"']


def test_a_run_with_a_good_verify_json_reads_both(tmp_path):
    _write(tmp_path / "x", "m", summary(segments=[{"name": "a", "duration_s": None,
                                                   "margins": None}]))
    (tmp_path / "x" / "m" / "verify.json").write_text(json.dumps(verify(failures=["f"])))
    r = read_runs(tmp_path / "x")["m"]
    assert r.verify == verify(failures=["f"]) and r.summary["segments"][0]["name"] == "a"


def test_unreadable_and_invalid_files_in_full(tmp_path):
    """A summary.json that cannot be read, that is not JSON, or not UTF-8: one Problem each, with
    the reason as the OS or the json module states it (the oracle: the same call made here).
    Unreadable: a link to /proc/self/mem, a regular file whose first page is never mapped (EIO;
    a permission would not stop root, who runs these tests in CI)."""
    (tmp_path / "x" / "dir").mkdir(parents=True)
    (tmp_path / "x" / "dir" / "summary.json").symlink_to("/proc/self/mem")
    try:
        Path("/proc/self/mem").read_bytes()
    except OSError as e:
        eio = e.strerror
    _write(tmp_path / "x", "brace", "{")
    (tmp_path / "x" / "latin").mkdir()
    (tmp_path / "x" / "latin" / "summary.json").write_bytes(b'{"status": "\xe9"}')
    try:
        json.loads("{")
    except ValueError as e:
        brace = f"invalid JSON ({e})"
    try:
        b'{"status": "\xe9"}'.decode("utf-8")
    except UnicodeDecodeError as e:
        latin = f"invalid JSON ({e})"
    with pytest.raises(InputError) as ei:
        read_runs(tmp_path / "x")
    got = sorted((Path(p.file).relative_to(tmp_path / "x").as_posix(), p.line, p.field,
                  p.expected, p.found) for p in ei.value.problems)
    assert got == [("brace/summary.json", 1, "", "JSON", brace),
                   ("dir/summary.json", None, "", "a readable file", eio),
                   ("latin/summary.json", None, "", "JSON", latin)]


def test_what_compare_reads_may_be_null_or_absent(tmp_path):
    """An infeasible mission has no durations (null); a summary may have no segment list and a
    verify.json no failure list; a value of 41 characters is cut, as are longer ones."""
    s = summary("infeasible", total=None, move=None)
    del s["segments"]
    _write(tmp_path / "x", "m", s)
    v = verify(False)
    del v["failures"]
    (tmp_path / "x" / "m" / "verify.json").write_text(json.dumps(v))
    r = read_runs(tmp_path / "x")["m"]
    assert r.summary["total_duration_s"] is None and r.verify["passed"] is False
    assert _full(run(v=verify()), {"m": MissionRun("m", Path("m"), summary(), v)}) == [
        ("verify passed", True, False, REGRESSION, "failed")]
    _write(tmp_path / "y", "m", dict(summary(), status="b" * 39))
    with pytest.raises(InputError) as ei:
        read_runs(tmp_path / "y")
    assert [p.found for p in ei.value.problems] == ['"' + "b" * 36 + "..."]
    # a bad margins object does not hide the next segment's problems
    _write(tmp_path / "z", "m", summary(segments=[{"name": "a", "margins": [1]}, {"name": 2}]))
    with pytest.raises(InputError) as ei:
        read_runs(tmp_path / "z")
    assert [p.field for p in ei.value.problems] == ["segments[0].margins", "segments[1].name"]


def test_the_rules_at_their_boundaries():
    """Exactly at rtol (+ atol) is no change, on both sides; a margin reaching 0 is not
    violated, one going below 0 from exactly 0 is; the table gets both values."""
    def full(b, n, **kw):
        return [(c.metric, c.baseline, c.new, c.kind, c.detail)
                for c in compare_runs(b, n, **kw).changes]

    at = dict(rtol=0.25, atol=0.0)      # 8 · 1.25 = 10 and 8 · 0.75 = 6, exactly
    assert full(run(s=summary(total=8.0)), run(s=summary(total=10.0)), **at) == []
    assert full(run(s=summary(total=8.0)), run(s=summary(total=6.0)), **at) == []
    assert full(run(s=summary(total=8.0)), run(s=summary(total=10.5)), **at) == [
        ("total_duration_s", 8.0, 10.5, REGRESSION, "+31.2% (> 25.0%)")]
    segs = lambda t: [{"name": "a", "duration_s": 4.0, "margins": {"tilt": t}}]  # noqa: E731
    m = "segment a margin tilt"
    assert full(run(s=summary(segments=segs(0.0))), run(s=summary(segments=segs(-0.001)))) == [
        (m, 0.0, -0.001, REGRESSION, "margin now negative (violated)")]
    assert full(run(s=summary(segments=segs(0.01))), run(s=summary(segments=segs(0.0)))) == []
    half = dict(rtol=0.125, atol=0.0)    # 0.25 − 0.125: a drop of exactly rtol
    assert full(run(s=summary(segments=segs(0.25))), run(s=summary(segments=segs(0.125))),
                **half) == []
    assert full(run(s=summary(segments=segs(0.25))), run(s=summary(segments=segs(0.0625))),
                **half) == [(m, 0.25, 0.0625, REGRESSION, "dropped by 0.188 (> 0.125)")]
    bad = summary("infeasible")
    assert full(run(s=bad), run()) == [("status", "infeasible", "ok", IMPROVEMENT,
                                        "now feasible")]
    assert full(run(s=bad), run(s=summary("error"))) == [("status", "infeasible", "error",
                                                          NOTE, "")]
    # one run ok, the other not: durations are not compared
    assert full(run(s=summary(total=10.0)), run(s=summary("infeasible", total=99.0))) == [
        ("status", "ok", "infeasible", REGRESSION, "")]


def test_table_order_and_the_regression_list():
    """Regressions first, then improvements, then notes, whatever the missions' names; every
    mission with a regression named, in order."""
    base = {**run("a", s=summary(total=10.0)), **run("b", s=summary(total=10.0)),
            **run("y", s=summary(total=10.0)), **run("z", s=summary(total=10.0))}
    new = {**run("a", s=summary(total=9.0)), **run("y", s=summary(total=12.0)),
           **run("z", s=summary(total=11.0))}
    new["b"] = MissionRun("b", Path("b"), summary(total=10.0), verify())
    rows = comparison_table(compare_runs(base, new)).splitlines()
    kinds = [(r.split()[0], r.split()[4]) for r in rows[2:6]]
    assert kinds == [("y", "regression"), ("z", "regression"), ("a", "improvement"),
                     ("b", "note")]
    # b has a note (verified only in the new run): it is not unchanged
    assert rows[-2] == "4 missions: 2 with regressions (y, z), 1 with improvements, 0 unchanged"


def test_folder_problems_in_full(tmp_path):
    with pytest.raises(InputError) as ei:
        read_runs(tmp_path / "nowhere")
    assert str(ei.value) == f"{tmp_path / 'nowhere'}: expected an output folder of amplan " \
                            f"plan, found no such folder"
    _write(tmp_path / "b", "m", summary())
    assert read_runs(tmp_path / "b")["m"].name == "m"
    _write(tmp_path / "x", "bad", "{")
    with pytest.raises(InputError) as ei:
        compare_dirs(tmp_path / "x", tmp_path / "missing")
    lines = str(ei.value).splitlines()
    assert len(lines) == 2 and "invalid JSON" in lines[0] and lines[1].endswith(
        "found no such folder")
