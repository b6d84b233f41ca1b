"""The typed run summary (issue 22): real summaries validate and round-trip, bad ones are
refused naming the key, ``rths summary schema`` / ``validate``."""

import json

import pytest
from rths_cli_helpers import PAPER, rths

import rths as api
from rths_master.kinds import KINDS
from rths_master.summary_model import RunSummary, SummaryError, checked, dump, parse

CASE = PAPER / "elcentro20_amd.toml"
# 5 s of lead-in at rest + 1 s of record: the building moves, the peaks are not all 0
SHORT = ("--set", "run.duration_s=6")


@pytest.fixture(scope="module")
def summaries(tmp_path_factory):
    """summary.json of a real ``rths simulate`` and of a real afap ``rths run``."""
    tmp = tmp_path_factory.mktemp("summaries")
    out = {}
    for name, cmd in (("simulate", ["simulate"]),
                      ("afap", ["run", "--pace", "afap", "--insecure", "--no-report",
                                "--quiet"])):
        f = tmp / f"{name}.json"
        p = rths(*cmd, CASE, *SHORT, "--set", f"run.out_dir='{tmp}'", "--summary", f,
                 "--out", tmp / f"{name}.mcap", cwd=tmp)
        assert p.returncode == 0, p.stderr
        out[name] = f
    return out


def test_real_summaries_validate_and_round_trip(summaries):
    for name, f in summaries.items():
        d = json.loads(f.read_text())
        s = RunSummary.model_validate(d)
        again = s.model_dump(mode="json", exclude_unset=True)
        assert again == d and list(again) == list(d), name  # same keys, values, order
        assert dump(s) == checked(d) == d
        assert s.steps == 3000 and s.status == "completed" and s.peak_drift_m > 0
        # every top-level key is one the model names (none passes untyped as an extra)
        assert not s.model_extra, (name, sorted(s.model_extra))
        assert s.recording.path and s.verdict is not None and s.latency is not None
    afap = parse(json.loads(summaries["afap"].read_text()))
    assert set(afap.latency.per_slave) == {"actuator", "table"}
    assert afap.latency.per_slave["actuator"].exchanges == 3000
    assert afap.recording.confirmed and afap.run_id and afap.exit_codes["master"] == 0
    assert afap.security == "insecure" and afap.insecure_nodes


def test_rths_summary_validate_accepts_real_and_refuses_a_missing_key(summaries, tmp_path):
    p = rths("summary", "validate", summaries["afap"])
    assert p.returncode == 0 and "a run summary (completed, 3,000 steps" in p.stdout
    d = json.loads(summaries["simulate"].read_text())
    del d["steps"]
    d["tracking"]["table"]["J9"] = 1.0  # a closed row: an unknown key is refused too
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    p = rths("summary", "validate", bad)
    assert p.returncode == 1 and "is not a run summary" in p.stderr
    assert "missing key 'steps'" in p.stderr and "unknown key 'tracking.table.J9'" in p.stderr
    bad.write_text("{not json")
    p = rths("summary", "validate", bad)
    assert p.returncode == 1 and "is not JSON" in p.stderr


def test_a_missing_or_mistyped_key_is_refused_naming_it():
    summary, _ = api.simulate(api.load_config(None, ["run.duration_s=0.5",
                                                     "ground_motion.pad_s=0.1"]))
    assert checked(summary) == summary
    for key, value in (("status", "done"), ("dt_s", "fast")):
        with pytest.raises(SummaryError, match=f"^{key}: "):
            parse({**summary, key: value})
    d = dict(summary)
    d.pop("per_story")
    with pytest.raises(SummaryError, match="missing key 'per_story'"):
        parse(d)
    lat = {k: v for k, v in summary["latency"].items() if k != "budget_ms"}
    with pytest.raises(SummaryError, match="missing key 'latency.budget_ms'"):
        parse({**summary, "latency": lat})


def test_open_sections_keep_keys_the_model_does_not_name():
    summary, _ = api.simulate(api.load_config(None, ["run.duration_s=0.5",
                                                     "ground_motion.pad_s=0.1"]))
    # an older summary without the optional sections, a newer one with keys this model does
    # not know in its open sections: both validate and keep what they hold
    old = {k: v for k, v in summary.items() if k not in ("latency", "verdict", "recording")}
    assert checked(old) == old
    new = {**summary, "future_node": {"rejected": 0},
           "latency": {**summary["latency"], "new_figure_ms": 1.5},
           "recording": {**summary["recording"], "new_count": 3}}
    assert checked(new) == new
    s = parse(new)
    assert s.latency.model_extra == {"new_figure_ms": 1.5}
    assert s.recording.model_extra == {"new_count": 3} and s.recording.lost == 0
    assert s.model_extra == {"future_node": {"rejected": 0}}


def test_the_model_has_a_peak_field_per_site_kind():
    fields = RunSummary.model_fields
    for k in KINDS.values():
        assert k.peak_key in fields and fields[k.peak_key].is_required()


def test_rths_summary_schema_prints_and_writes_the_model_schema(tmp_path):
    p = rths("summary", "schema")
    assert p.returncode == 0
    sch = json.loads(p.stdout)
    assert sch == RunSummary.model_json_schema()
    assert {"status", "steps", "per_story", "tracking", "limit_trips"} <= set(sch["required"])
    assert "latency" not in sch["required"]  # an optional section
    assert "[m]" in sch["properties"]["peak_drift_m"]["description"]  # the unit, said
    out = tmp_path / "schema.json"
    p = rths("summary", "schema", "--out", out)
    assert p.returncode == 0 and json.loads(out.read_text()) == sch


def test_the_api_results_give_the_typed_summary():
    res = api.simulate(api.load_config(None, ["run.duration_s=0.5", "ground_motion.pad_s=0.1"]))
    s = res.typed_summary()
    assert isinstance(s, RunSummary) and s.steps == 250 and dump(s) == res.summary
    assert s.tracking["actuator"].J1_mm == res.summary["tracking"]["actuator"]["J1_mm"]


def test_a_test_refused_before_its_first_step_builds_a_valid_summary():
    # the shape `rths master` writes when another master holds the run or the handshake
    # fails: no step, no latency section, the run id; then a node's own section
    from rths_master.core import StepCore
    from rths_master.ground import prepare_ground
    from rths_master.summary import build_summary

    cfg = api.load_config(None, ["run.duration_s=0.5", "ground_motion.pad_s=0.1"])
    core = StepCore(cfg, *prepare_ground(cfg))
    s = build_summary(cfg, core.rec, pace="afap", status="aborted", abort_reason="refused: x",
                      steps=0, stories=core.stories, run={"run_id": "r1"})
    assert s["steps"] == 0 and s["run_id"] == "r1" and "latency" not in s
    assert s["abort_reason"] == "refused: x" and s["amd_limit_tripped_step"] is None
    assert checked({**s, "refused": {"other_master": {"pid": 1}}})["refused"]
    with pytest.raises(TypeError):  # the old positional call: refused, not misread
        build_summary(cfg, "afap", "aborted", None, 0, core.rec)


def test_a_summary_that_does_not_match_its_schema_is_kept_untyped_not_lost(caplog):
    """A builder/model mismatch (a bug) at the end of a test: the summary is returned
    whole, untyped, the problem named in it and logged; never raised (the test's summary
    would be lost)."""
    import logging

    from rths_master.core import StepCore
    from rths_master.ground import prepare_ground
    from rths_master.summary import build_summary

    cfg = api.load_config(None, ["run.duration_s=0.5", "ground_motion.pad_s=0.1"])
    core = StepCore(cfg, *prepare_ground(cfg))
    good = build_summary(cfg, core.rec, pace="afap", status="completed", steps=10,
                         stories=core.stories)
    assert "summary_schema_error" not in good  # the canary: a real one validates
    with caplog.at_level(logging.ERROR, logger="rths_master.summary"):
        s = build_summary(cfg, core.rec, pace="afap", status="completed", steps=10,
                          stories=core.stories, latency={"budget_ms": "not a number"})
    assert s["steps"] == 10 and s["peak_drift_m"] == good["peak_drift_m"]
    assert "latency.budget_ms" in s["summary_schema_error"]
    assert "does not match its schema" in caplog.text
