"""bench/budgets.toml and its check (bench/budgets.py): every budget names a declared bench figure
and says why; a figure beyond its budget is reported with its budget and margin and makes
`python -m bench` exit non-zero; a budget whose figure was not measured is not checked."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench import __main__ as runner
from bench import budgets


def test_every_budget_names_a_declared_figure_and_a_reason():
    declared = set(runner.figure_names())
    loaded = budgets.load()
    assert loaded
    for b in loaded:
        assert b.figure in declared, b.figure
        assert len(b.why) > 20, b.figure
    names = {b.figure for b in loaded}
    # the figures the soft arm's firmware keeps a budget for
    assert {"fw_static_ram", "fw_stack_never_touched", "fw_flash", "fw_tick_cpu_load_4ch_1khz_hold",
            "fw_tick_load_max_bend_stream_1khz", "fw_imu_decode_cycles_per_report"} <= names


def test_a_breach_is_reported_with_budget_and_margin():
    bs = [budgets.Budget("ram", 7050.0, True, "why"), budgets.Budget("stack", 256.0, False, "why"),
          budgets.Budget("unmeasured", 1.0, True, "why")]
    lines, breaches = budgets.check([{"name": "ram", "value": 7100, "unit": "bytes"},
                                     {"name": "stack", "value": 300, "unit": "bytes"}], bs)
    assert len(lines) == 2 and len(breaches) == 1
    assert "ram" in breaches[0] and "7050" in breaches[0] and "-50" in breaches[0]
    assert "+44" in lines[1]
    _, none = budgets.check([{"name": "ram", "value": 7050, "unit": "bytes"}], bs)  # at the limit: within
    assert none == []
    _, nan = budgets.check([{"name": "ram", "value": float("nan"), "unit": "bytes"}], bs)
    assert len(nan) == 1


@pytest.mark.parametrize("body, message", [
    ('[[budget]]\nfigure = "x"\nmax = 1\nmin = 0\nwhy = "both"\n', "exactly one of max, min"),
    ('[[budget]]\nfigure = "x"\nmax = 1\n', "needs figure, max or min, and why"),
    ('[[budget]]\nfigure = "x"\nmax = 1\nwhy = "a"\n[[budget]]\nfigure = "x"\nmin = 0\nwhy = "b"\n', "two budgets"),
])
def test_malformed_budget_files_are_refused(tmp_path: Path, body: str, message: str):
    path = tmp_path / "budgets.toml"
    path.write_text(body)
    with pytest.raises(ValueError, match=message):
        budgets.load(path)


def test_the_runner_exits_non_zero_on_a_breach(tmp_path: Path, monkeypatch):
    import sys
    import types

    fake = types.ModuleType("bench_fake_module")
    fake.FIGURES = ("fw_static_ram",)
    fake.run = lambda: [{"name": "fw_static_ram", "value": 8000, "unit": "bytes"}]
    monkeypatch.setitem(sys.modules, "bench_fake_module", fake)
    monkeypatch.setattr(runner, "BENCH_MODULES", ["bench_fake_module"])
    assert runner.main(["--out", str(tmp_path / "b.json")]) == 1
    fake.run = lambda: [{"name": "fw_static_ram", "value": 7000, "unit": "bytes"}]
    assert runner.main(["--out", str(tmp_path / "b.json")]) == 0
