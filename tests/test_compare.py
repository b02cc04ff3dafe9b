"""Comparing two runs' tables: equal tables agree, a moved number or text is found."""

from __future__ import annotations

import pandas as pd
import pytest

from pdgc_core.cli import main as pdgc
from pdgc_core.publish.compare import compare_folders, compare_tables


def _table(reward: float = 10.0, policy: str = "CEsc") -> pd.DataFrame:
    return pd.DataFrame({"policy": [policy, "PPO"], "mean_reward": [reward, 20.0], "seconds": [1.0, 2.0]})


def test_a_table_agrees_with_itself_and_clock_columns_are_ignored():
    d = compare_tables("t", _table(), _table().assign(seconds=[9.0, 9.0]))
    assert d.within(0.0) and d.max_abs == 0.0


def test_a_moved_number_is_measured_against_its_column_scale():
    d = compare_tables("t", _table(10.0), _table(10.002))
    assert d.max_abs == pytest.approx(0.002)
    assert d.max_rel == pytest.approx(0.002 / 20.0)  # the column's largest value is 20
    assert d.within(1e-3) and not d.within(1e-5)


def test_other_text_columns_or_shapes_are_problems():
    assert compare_tables("t", _table(), _table(policy="CMort")).problem.startswith("column policy")
    assert "shape" in compare_tables("t", _table(), _table().iloc[:1]).problem


def test_folders_and_the_command(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    _table().to_csv(a / "x.csv", index=False)
    _table(10.5).to_csv(b / "x.csv", index=False)
    assert [d.name for d in compare_folders(a, b)] == ["x.csv"]
    assert pdgc(["compare", str(a), str(b)]) == 1 and "DIFFERS  x.csv" in capsys.readouterr().out
    assert pdgc(["compare", str(a), str(b), "--rtol", "0.1"]) == 0
    assert pdgc(["compare", str(a), str(tmp_path / "none")]) == 2
