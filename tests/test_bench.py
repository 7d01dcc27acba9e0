"""The bench runs in its quickest mode and reports every row group of its explicit list.

The test checks the rows, their targets and the JSON, not the timings (they depend on the
machine and its load).
"""

from __future__ import annotations

import json

import pytest

from drake_pio import bench
from drake_pio.bench import ROWS, Target, status


def test_rows_are_an_explicit_list_of_importable_functions():
    import importlib
    groups = [g for g, _ in ROWS]
    assert len(groups) == len(set(groups)), "group names are unique"
    for _, spec in ROWS:
        module, _, name = spec.partition(":")
        assert callable(getattr(importlib.import_module(module), name)), spec


def test_target_checks_and_status():
    assert status({"ratio": 1.1, "target": Target("ratio", "<=", 1.2)}) == "pass"
    assert status({"ratio": 1.3, "target": Target("ratio", "<=", 1.2)}) == "miss"
    assert status({"value": 0.3, "target": Target("value", ">=", 0.2)}) == "pass"
    assert status({"value": None, "target": Target("value", ">=", 0.2)}) == ""
    assert status({"value": 1.0, "target": "informative"}) == ""
    assert str(Target("ratio", "<=", 1.5, "numpy loop")) == "<= 1.5x reference (numpy loop)"
    with pytest.raises(ValueError, match="quantity must be 'value' or 'ratio'"):
        Target("speed", "<=", 1.0)


#: Rows with a target that the bench must always report (one per target of the bench).
_TARGET_ROWS = [
    "closed loop continuous: PIObserver drake, policy hold (default)",
    "closed loop continuous: LuenbergerObserver drake, policy hold (default)",
    "closed loop discrete 1 ms: PIObserver drake, policy hold (default)",
    "closed loop discrete 1 ms: LuenbergerObserver drake, policy hold (default)",
    "api_observer discrete, per sample (beam, 21 states, Drake Simulator)",
    "noisy beam scenario (continuous: 3 PIO + 3 API, 0.02 s)",
    "drake-pio run (default scenario, beam_noisy_discrete), wall, fastest of 3",
]

#: Rows that give the measured floor of a missed target.
_FLOOR_ROWS = [
    "closed loop continuous: hand-built LinearSystem, y through a Python pass-through (floor of "
    "a Python guard)",
    "closed loop discrete 1 ms: hand-built LinearSystem, y through a Python pass-through (floor "
    "of a Python guard)",
    "closed loop continuous: hand-built LinearSystem, y through a C++ SymbolicVectorSystem "
    "guard (floor of a C++ guard)",
    "closed loop discrete 1 ms: hand-built LinearSystem inside a sub-Diagram (floor of a block)",
    "MeasurementGuard per call (float, m = p = 1: u checked, y guarded)",
    "noisy beam scenario (continuous without its API-Observers: the floor of the rest: 3 PIO + "
    "0 API, 0.02 s)",
    "noisy beam scenario (continuous, the API-Observers' states at zero cost: the floor of any "
    "realisation: 3 PIO + 0 API + 198 zero-cost states in place of 3 API, 0.02 s)",
    "Drake floor: empty Python discrete update, same ports and sources",
    "api_observer discrete bank step timed inside the Simulator's update",
    "api_observer discrete with a no-op bank step (its update: ports, the check of u)",
    "observer's update + bank step inside the Simulator",
    "api_observer discrete without its check of u (the floor of this update)",
]


@pytest.mark.slow
def test_quick_bench_writes_every_row_group_as_json(tmp_path, capsys):
    path = tmp_path / "bench.json"
    assert bench.main(quick=True, json_path=str(path)) == 0
    table = capsys.readouterr().out
    assert "pass/miss" in table and "target" in table
    data = json.loads(path.read_text())
    assert data["quick"] is True
    rows = data["rows"]
    assert not [r for r in rows if r["name"].endswith("FAILED")], \
        [r["target"] for r in rows if r["name"].endswith("FAILED")]
    assert {r["group"] for r in rows} == {g for g, _ in ROWS}, "every group reports rows"
    names = {r["name"]: r for r in rows}
    for name in _TARGET_ROWS:
        assert name in names, name
        check = names[name]["target_check"]
        assert check["op"] in ("<=", ">=") and check["bound"] > 0
        assert names[name]["status"] in ("pass", "miss", "")
    assert names[_TARGET_ROWS[4]]["target_check"] == {"quantity": "ratio", "op": "<=",
                                                      "bound": 1.5}
    assert names[_TARGET_ROWS[5]]["target_check"] == {"quantity": "value", "op": ">=",
                                                      "bound": 0.2}
    assert names[_TARGET_ROWS[6]]["value"] is None, "quick mode does not run drake-pio run"
    probes = [r for r in rows if r["group"].startswith("host")]
    assert [r["group"] for r in probes] == ["host (start)", "host (end)"]
    assert rows[0] is probes[0] and rows[-1] is probes[1], "the host probe opens and closes the table"
    assert all(isinstance(r["value"], float) and r["value"] > 0 for r in probes)
    for name in _FLOOR_ROWS:
        assert name in names, name
        assert isinstance(names[name]["value"], float) and names[name]["value"] > 0, name
    for r in rows:
        if r["status"]:
            assert isinstance(r["value"], float)


def test_bench_json_to_stdout_and_cli(capsys):
    from drake_pio.cli import main
    assert main(["bench", "--quick", "--only", "gain grid", "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [r["group"] for r in data["rows"]] == ["gain grid"]
    assert data["rows"][0]["target_check"] == {"quantity": "value", "op": "<=", "bound": 1.0}
