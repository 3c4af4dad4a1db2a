"""``gazeassist bench assist`` through the real CLI: the table and CSV, and a bad --cases."""

from __future__ import annotations

import pandas as pd
from typer.testing import CliRunner

from gazeassist.base.errors import GazeassistError
from gazeassist.cli import app

runner = CliRunner()


def test_bench_assist_writes_the_table(tmp_path):
    out = tmp_path / "b.csv"
    res = runner.invoke(app, ["bench", "assist", "--steps", "100", "--baseline-steps", "100", "--cases", "2x1",
                              "--csv", str(out)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out)
    assert set(df["implementation"]) >= {"gazeassist", "ada-style baseline"}
    assert (df["max_abs_diff"].dropna() < 1e-9).all()


def test_bench_assist_bad_cases_is_a_user_error():
    res = runner.invoke(app, ["bench", "assist", "--cases", "3y"])
    assert isinstance(res.exception, GazeassistError) and "--cases" in str(res.exception)
