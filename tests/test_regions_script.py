"""scripts/regions.py on coarse grids: the files it writes, read back, and its bad
arguments named (the optimal boundary, CasADi, is not solved here)."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import regions  # noqa: E402

import f8stall  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("regions")
    (out / "region-boundary.csv").write_text(
        "plane,axis,value,alpha0_limit_deg,status,solve_s\n"
        "alpha_q,q0_deg_s,0.0,38.1,Solve_Succeeded,1.0\n"
    )
    regions.main(["--quick", "--step-deg", "5", "--out", str(out)])
    return out


def test_the_summary_has_each_law_on_each_plane(out):
    rows = list(csv.DictReader((out / "regions.csv").open()))
    assert [(r["controller"], r["plane"]) for r in rows] == [
        (law, plane)
        for law in ("linear (LQR)", "2nd order", "3rd order")
        for plane in ("alpha_q", "alpha_theta")
    ]
    for r in rows:
        # 0..45 deg by 5, and -25..25 deg/s or -45..45 deg by 5.
        assert int(r["starts"]) == 10 * (11 if r["plane"] == "alpha_q" else 19)
        assert int(r["strict_starts"]) <= int(r["practical_starts"])
        assert int(r["practical_starts"]) <= int(r["no_departure_starts"])
        # The envelopes of the laws (25.75 to 27.12 deg) on a 5 deg grid.
        assert float(r["strict_envelope_at_trim_deg"]) == 25.0


def test_the_maps_read_back_as_flown(out):
    names, maps = regions.load_maps(out / "regions.npz")
    assert names == ["linear (LQR)", "2nd order", "3rd order"]
    again = f8stall.recovery_region(
        f8stall.GarrardJordanPolicy(3), plane="alpha_theta", **regions.grid("alpha_theta", 5.0)
    )
    stored = maps[("3rd order", "alpha_theta")]
    for key in ("alpha0_deg", "theta0_deg", "strict", "practical", "no_departure", "diverged"):
        np.testing.assert_array_equal(stored[key], again[key])


def test_the_figures_are_drawn_and_redrawn_from_the_file(out):
    for plane in ("alpha_q", "alpha_theta"):
        path = out / "figures" / f"region_{plane}.png"
        assert path.read_bytes()[:8] == PNG_MAGIC
        path.unlink()
    regions.main(["--figures-only", "--out", str(out)])
    for plane in ("alpha_q", "alpha_theta"):
        assert (out / "figures" / f"region_{plane}.png").read_bytes()[:8] == PNG_MAGIC
    assert regions.read_boundary(out / "region-boundary.csv")[0]["alpha0_limit_deg"] == 38.1


def test_bad_arguments_are_named(tmp_path, capsys):
    with pytest.raises(SystemExit):
        regions.parse_args(["--step-deg", "0"])
    assert "--step-deg 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        regions.parse_args(["--ac-policy", str(tmp_path / "none.json")])
    assert "none.json" in capsys.readouterr().err


def test_the_committed_maps_are_todays_flights_and_stay_inside_the_optimal_boundary():
    names, maps = regions.load_maps(ROOT / "results" / "regions.npz")
    assert names[:3] == ["linear (LQR)", "2nd order", "3rd order"]
    stored = maps[("3rd order", "alpha_q")]
    # Every 20th row of the committed grid, flown again by today's build.
    rows = stored["q0_deg_s"][::20]
    for q0 in rows:
        again = f8stall.recovery_region(
            f8stall.GarrardJordanPolicy(3),
            alpha0_deg=(0.0, 45.0, 0.25),
            q0_deg_s=(float(q0), float(q0), 0.25),
        )
        i = list(stored["q0_deg_s"]).index(q0)
        for c in ("strict", "practical", "no_departure", "diverged"):
            np.testing.assert_array_equal(again[c][0], stored[c][i], err_msg=f"{c} q0 {q0}")
    # Beyond the optimal limit of a solved row no command of the elevator reaches trim
    # inside the box, so no controller recovers there; in the committed maps none even
    # avoids departure there.
    boundary = regions.read_boundary(ROOT / "results" / "region-boundary.csv")
    assert len(boundary) == 10
    for b in boundary:
        for name in names:
            r = maps[(name, b["plane"])]
            row = list(r[b["axis"]]).index(b["value"])
            beyond = r["alpha0_deg"] > b["alpha0_limit_deg"]
            assert not r["no_departure"][row, beyond].any(), (name, b)


@pytest.mark.slow
def test_a_boundary_row_solves_again_to_the_committed_limit():
    """CasADi/IPOPT: the row q0 = -10 deg/s of results/region-boundary.csv."""
    [point] = regions.solve_boundary({"alpha_q": (-10.0,)})
    committed = {
        (b["plane"], b["value"]): b
        for b in regions.read_boundary(ROOT / "results" / "region-boundary.csv")
    }
    assert point["status"] == "Solve_Succeeded"
    assert point["alpha0_limit_deg"] == committed[("alpha_q", -10.0)]["alpha0_limit_deg"]
