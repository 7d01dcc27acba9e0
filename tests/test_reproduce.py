"""drake-pio reproduce: every scenario of a folder through the sweep, and the report page."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from drake_pio import reproduce as rp
from drake_pio.sweep import SerialExecutor
from drake_pio.scenarios.sweeps import scenario_claims


def _write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text)
    return p


TOY = "kind: sweep_toy\npole: {pole}\ndisturbance: {d}\nsimulator:\n  duration: {T}\n  config: {{integration_scheme: runge_kutta3}}\n"


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce")
    diagrams = root / "diagrams"
    _write(diagrams, "toy_step.yaml", TOY.format(pole=3.0, d=1.5, T=3.0))
    _write(diagrams, "toy_free.yaml", TOY.format(pole=3.0, d=0.0, T=0.3))
    _write(diagrams, "unknown_kind.yaml", "kind: no_such_scenario\n")
    res = rp.reproduce(root / "out", diagrams=diagrams, executor=SerialExecutor(), progress=False)
    return root, res


def test_every_scenario_runs_and_failures_are_reported(reproduced):
    root, res = reproduced
    assert [r["id"] for r in res.records] == ["toy_free", "toy_step", "unknown_kind"]
    assert [r["id"] for r in res.failed] == ["unknown_kind"]
    assert "unknown kind 'no_such_scenario'" in res.failed[0]["error"]
    assert (root / "out" / "toy_step" / "toy_response.png").is_file(), "figures in one folder"


def test_claims_measured_with_verdicts(reproduced):
    _, res = reproduced
    by = {c["scenario"]: c for c in res.claims}
    assert by["toy_step"]["verdict"] == "reproduced", by["toy_step"]["measured"]
    assert by["toy_free"]["verdict"] == "not reproduced", "0.3 s is too short to settle: said so"


def test_report_shows_figures_beside_claims(reproduced):
    root, res = reproduced
    md = res.report_md.read_text()
    assert "![toy_response](toy_step/toy_response.png)" in md
    fig_at = md.index("![toy_response](toy_step/toy_response.png)")
    claim_at = md.index("✅ **reproduced** — *P-type state feedback", fig_at)
    assert claim_at - fig_at < 200, "the claim follows its figure"
    assert "\\|e(T)\\|" in md, "pipes in cells are escaped in Markdown tables"
    assert "**Failed**: `ValueError`" in md
    page = res.report_html.read_text()
    assert "<img src='toy_step/toy_response.png'" in page
    assert "class='claim fail'" in page and "class='claim pass'" in page
    assert "2/3 scenarios ran; claims: 1 reproduced, 0 partly, 1 not reproduced" in md


def test_resume_keeps_finished_scenarios(reproduced, tmp_path):
    root, res = reproduced
    again = rp.reproduce(root / "out", diagrams=root / "diagrams", executor=SerialExecutor(),
                         progress=False, resume=True, only=["toy_step", "toy_free"])
    assert [r["finished"] for r in again.records] == [r["finished"] for r in res.records[:2]]
    with pytest.raises(ValueError, match=r"no scenario \['nope'\]"):
        rp.reproduce(tmp_path, diagrams=root / "diagrams", only=["nope"], progress=False)


@pytest.mark.parametrize("verdict, cls", [
    ("reproduced", "pass"), ("not reproduced", "fail"), ("partly reproduced", "partial"),
    ("does not hold", "fail"), ("holds", "pass"), ("see notes", "other"),
    # the head of the verdict decides, not a negation in its explanation
    ("partly reproduced: acceptable, and not worse than the measured loop", "partial"),
    ("reproduced with the exact valve law; not with a 5 % error", "partial"),
    ("not reproduced: the least change is P's", "fail")])
def test_verdict_class(verdict, cls):
    assert rp.verdict_class(verdict) == cls


def test_claims_must_have_the_protocol_keys(monkeypatch):
    from drake_pio.scenarios import base
    from drake_pio.scenarios.base import ScenarioResult
    import toy

    reg = base.discover()["sweep_toy"]
    monkeypatch.setitem(base._REGISTRY, "sweep_toy",
                        base._Registration("sweep_toy", reg.config_type, reg.run,
                                           lambda result: [{"claim": "x", "verdict": "holds"}],
                                           reg.summary))
    with pytest.raises(TypeError, match=r"claims\(result\)\[0\] must be a dict with keys claim, "
                                        r"measured, verdict"):
        scenario_claims("sweep_toy", ScenarioResult(name="t"))
    del toy


def test_cli_arguments():
    parser = argparse.ArgumentParser()
    rp.add_arguments(parser)
    args = parser.parse_args(["--out", "x", "--workers", "0"])
    assert rp.run_from_args(args) == 2


_CALLS = []


def _counted_job(x):
    _CALLS.append(x)
    return {"y": 2.0 * x, "nan": float("nan")}


def test_run_family_reads_and_stores_points_in_the_family_cache(tmp_path):
    from drake_pio.scenarios.base import family_cache, run_family

    calls, job = _CALLS, _counted_job
    calls.clear()
    with family_cache(tmp_path / "points"):
        first = run_family(job, [{"x": 1.0}, {"x": 2.0}], workers=1)
        assert calls == [1.0, 2.0]
        again = run_family(job, [{"x": 2.0}, {"x": 3.0}, {"x": 1.0}], workers=1)
    assert calls == [1.0, 2.0, 3.0], "the cached points are not run again"
    assert [v["y"] for v in again] == [4.0, 6.0, 2.0] and again[2]["y"] == first[0]["y"]
    run_family(job, [{"x": 1.0}], workers=1)
    assert calls[-1] == 1.0, "outside the block nothing is cached"


def test_reproduce_runs_the_declared_family_points_first(tmp_path):
    from drake_pio.scenarios.base import family_key
    from toy import toy_closed_loop

    diagrams = tmp_path / "diagrams"
    _write(diagrams, "fam_a.yaml", "kind: sweep_toy_family\npoles: [2.0, 3.0]\nduration: 0.5\n")
    _write(diagrams, "fam_b.yaml", "kind: sweep_toy_family\npoles: [3.0, 4.0]\nduration: 0.5\n")
    points = rp.family_points(sorted(diagrams.glob("*.yaml")), tmp_path / "cache")
    assert [p["case"]["pole"] for p in points] == [2.0, 3.0, 4.0], "a shared point is listed once"
    res = rp.reproduce(tmp_path / "out", diagrams=diagrams, executor=SerialExecutor(), progress=False)
    assert not res.failed and all(r["status"] == "ok" for r in res.point_records)
    assert len(res.point_records) == 3
    cache = tmp_path / "out" / "_family_points"
    assert sorted(f.stem for f in cache.glob("*.pkl")) == sorted(
        family_key(toy_closed_loop, {"pole": p, "duration": 0.5}) for p in (2.0, 3.0, 4.0))
    by = {r["id"]: r["value"]["metrics"] for r in res.records}
    direct = toy_closed_loop(pole=3.0, duration=0.5)
    assert by["fam_a"][1]["int_e2"] == by["fam_b"][0]["int_e2"] == direct["int_e2"]
