"""make validate's report: rows kept per problem, so that re-running some keeps the others."""

from __future__ import annotations

import json

import pytest

from ashfall import validation


@pytest.fixture
def fake_problems(monkeypatch):
    calls = []

    def problem(name, value, ok):
        def run(out):
            calls.append(name)
            return [(f"{name} row", value, "≤ 1", ok, "note", f"{name}.png")]

        return run

    monkeypatch.setattr(
        validation,
        "PROBLEMS",
        {"first": problem("first", 0.5, True), "second": problem("second", "n/a", False)},
    )
    return calls


def test_report_keeps_rows_of_problems_not_rerun(tmp_path, fake_problems):
    assert validation.main(["--out", str(tmp_path)]) == 1  # "second" fails
    first = json.loads((tmp_path / "rows" / "first.json").read_text())
    assert first["rows"][0]["measured"] == "5.000e-01" and first["rows"][0]["pass"]
    assert validation.main(["--out", str(tmp_path), "--only", "first"]) == 0
    assert fake_problems == ["first", "second", "first"]
    report = (tmp_path / "report.md").read_text()
    assert "| first row | 5.000e-01 | ≤ 1 | yes |" in report
    assert "| second row | n/a | ≤ 1 | NO |" in report
    assert report.index("## first") < report.index("## second")


def test_unknown_problem_is_refused_before_any_work(tmp_path, fake_problems):
    with pytest.raises(SystemExit):
        validation.main(["--out", str(tmp_path), "--only", "no_such_problem"])
    assert fake_problems == [] and not (tmp_path / "rows").exists()
