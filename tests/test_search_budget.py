"""The search budget's ledger (``f8stall.compare.budget``) and its script: the studies'
CSVs and the hand runs summed per algorithm, a bad ledger named, the files written,
and the committed ledger's own totals."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import pytest

from f8stall.compare import budget

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import search_budget  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
HEADER = ",".join(budget.HAND_RUN_COLUMNS)


def _study(path: Path, *wall_s: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["trial,params,objective_practical_deg,env_steps,train_wall_s,state"]
    lines += [f'{k},"{{}}",0.0,100,{w},complete' for k, w in enumerate(wall_s)]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def tuning(tmp_path: Path) -> Path:
    _study(tmp_path / "sac.csv", 10.0, 20.5)
    _study(tmp_path / "wide" / "sac.csv", 100.0)
    _study(tmp_path / "wide" / "td3.csv", 7.0, 8.0, 9.0)
    # The trials' folders and files that are not a study are not counted.
    _study(tmp_path / "wide" / "trials" / "sac" / "sac.csv", 1e6)
    (tmp_path / "notes.csv").write_text("a,b\n1,2\n")
    (tmp_path / "hand-runs.csv").write_text(
        f'{HEADER}\nppo,2026-12-16,3,600,false,"A, B, C"\nsac,2026-12-21,2,50.5,true,AA\n'
    )
    return tmp_path


def test_the_budget_sums_every_study_and_every_round_of_hand_runs(tuning):
    rows = budget.search_budget(tuning)
    assert [(r["algorithm"], r["search"], r["runs"]) for r in rows] == [
        ("ppo", "by hand, 2026-12-16: A, B, C", 3),
        ("sac", "Optuna, sac.csv", 2),
        ("sac", "Optuna, wide/sac.csv", 1),
        ("sac", "by hand, 2026-12-21: AA", 2),
        ("td3", "Optuna, wide/td3.csv", 3),
    ]
    assert budget.totals_s(rows) == {"ppo": 600.0, "sac": 181.0, "td3": 24.0}
    assert [r["measured"] for r in rows] == [False, True, True, True, True]


@pytest.mark.parametrize(
    ("line", "named"),
    [
        ("dqn,2026,1,10,true,x", "'dqn'"),
        ("sac,2026,one,10,true,x", "'one'"),
        ("sac,2026,1,-5,true,x", "-5"),
        ("sac,2026,1,nan,true,x", "nan"),
        ("sac,2026,1,10,yes,x", "'yes'"),
    ],
)
def test_a_bad_ledger_row_is_named_with_its_line(tmp_path, line, named):
    path = tmp_path / "hand-runs.csv"
    path.write_text(f"{HEADER}\nppo,2026,1,10,true,fine\n{line}\n")
    with pytest.raises(ValueError, match=f"line 3.*{named}"):
        budget.read_hand_runs(path)


def test_a_ledger_with_a_missing_or_unknown_column_is_refused(tmp_path):
    path = tmp_path / "hand-runs.csv"
    path.write_text("algorithm,date,runs,worker_s,measured,what,hours\n")
    with pytest.raises(ValueError, match=r"unknown \['hours'\]"):
        budget.read_hand_runs(path)
    path.write_text("algorithm,date,runs,measured,what\n")
    with pytest.raises(ValueError, match=r"missing \['worker_s'\]"):
        budget.read_hand_runs(path)


def test_the_script_writes_the_table_and_the_figure(tuning, tmp_path):
    figure = tmp_path / "figures" / "search_budget.png"
    totals = search_budget.main(["--tuning", str(tuning), "--figure", str(figure)])
    assert totals == {"ppo": 600.0, "sac": 181.0, "td3": 24.0}
    rows = list(csv.DictReader((tuning / "budget.csv").open()))
    assert [r["measured"] for r in rows] == ["false", "true", "true", "true", "true"]
    assert figure.read_bytes().startswith(PNG_MAGIC)
    assert not list(tmp_path.rglob("*.tmp"))


def test_the_script_names_a_folder_without_a_study(tmp_path, capsys):
    with pytest.raises(SystemExit):
        search_budget.main(["--tuning", str(tmp_path / "none")])
    assert "not a folder" in capsys.readouterr().err


def test_the_script_names_a_bad_ledger_without_a_traceback(tmp_path, capsys):
    (tmp_path / "hand-runs.csv").write_text(f"{HEADER}\nsac,2026,1,inf,true,x\n")
    with pytest.raises(SystemExit):
        search_budget.main(["--tuning", str(tmp_path), "--figure", str(tmp_path / "f.png")])
    assert "line 2: runs 1 and worker_s inf must be finite" in capsys.readouterr().err
    assert not (tmp_path / "budget.csv").exists()


def test_the_committed_ledger_is_the_studies_and_the_hand_runs():
    # results/tuning/budget.csv is what the script computes from the folder as committed.
    tuning = ROOT / "results" / "tuning"
    assert (tuning / "budget.csv").read_text() == budget.budget_csv(budget.search_budget(tuning))
