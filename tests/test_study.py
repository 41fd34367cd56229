"""`amplan feedforward-study` (`make compare`): the paper's Fig. 4 comparison, end to end on a
short move (real planners, real FMU), through the command line."""
from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from amplan.cli import main
from conftest import short_move_mission

LABELS = ["flatness, full FF", "flatness, velocity FF", "flatness, no FF", "waypoint (Ruckig)",
          "waypoint retimed to flatness"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("study")
    (tmp / "m.yaml").write_text(short_move_mission("study", 0.5))
    r = CliRunner().invoke(main, ["feedforward-study", str(tmp / "m.yaml"), "-o", str(tmp / "out")])
    return r, tmp / "out"


def test_writes_compare_json_and_the_plot(study):
    r, out = study
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "compare.json").read_text())
    assert doc["schema"] == "amplan.compare/1" and doc["mission"] == "study"
    assert [x["label"] for x in doc["runs"]] == LABELS
    assert (out / "tracking.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for key in ("flatness", "waypoint", "waypoint_retimed"):
        assert (out / key / "plan.mcap").is_file()
    for label in LABELS:                       # the table on stdout, one row per run
        assert label in r.output
    assert "compare.json" in r.output and "tracking.png" in r.output


def test_the_paper_finding_holds(study):
    """Wei et al. Fig. 4: the same flatness plan tracks better with more feedforward; the
    retimed baseline flies exactly the flatness durations."""
    _, out = study
    runs = {x["label"]: x for x in json.loads((out / "compare.json").read_text())["runs"]}
    full, vel, none = (runs[f"flatness, {x}"] for x in ("full FF", "velocity FF", "no FF"))
    assert full["tool_rms_m"] < vel["tool_rms_m"] < none["tool_rms_m"]
    assert full["duration_s"] == vel["duration_s"] == none["duration_s"]
    assert runs["waypoint retimed to flatness"]["duration_s"] == pytest.approx(full["duration_s"],
                                                                               abs=1e-3)
    assert full["passed"] is True
    for x in runs.values():
        assert x["planner"] in ("flatness", "waypoint")
        assert 0 <= x["tool_rms_m"] <= x["tool_max_m"] and 0 <= x["base_rms_m"] <= x["base_max_m"]
    # a kinematic plan has no feedforward to give: the baseline flies with velocity setpoints
    assert runs["waypoint (Ruckig)"]["feedforward"] == "velocity"


def test_bad_input_exits_2_and_an_unknown_mission_name_1(tmp_path):
    r = CliRunner().invoke(main, ["feedforward-study", str(tmp_path / "none.yaml"), "-o",
                                  str(tmp_path / "o")])
    assert r.exit_code == 2 and "none.yaml" in r.output
    (tmp_path / "m.yaml").write_text(short_move_mission("study", 0.5))
    r = CliRunner().invoke(main, ["feedforward-study", str(tmp_path / "m.yaml"), "--name", "nope",
                                  "-o", str(tmp_path / "o")])
    assert r.exit_code == 1 and "no mission named 'nope'" in r.output
    assert not (tmp_path / "o" / "compare.json").exists()
