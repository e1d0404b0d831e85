"""``benchmarks.zones``: the convoy's counts and optimum by hand, both LPs agree."""

from __future__ import annotations

import pytest

from benchmarks.zones import convoy, main, measure


def test_convoy_counts_and_hand_optimum():
    """2 vehicles, 1 place (segment 1 of 4, 1 m at 1 m/s), releases 0 and 0.5 s, clearance
    0.2 s: agv0 occupies [1, 2] s, agv1 may enter at 2.2 s instead of 1.5 s, so it waits
    0.7 s: travel 4 and 4.7 s, mean 4.35 s (plus the LP's 1e-6 s margin / 2)."""
    r = measure(2, 1, 1)
    assert (r["zones"], r["occupancies"], r["pairs"]) == (1, 2, 1)
    assert r["consecutive_objective_s"] == pytest.approx(4.35, abs=1e-5)
    assert r["verified"]


def test_rows_consecutive_against_all_pairs():
    """5 vehicles through 3 places: 3 · 4 consecutive rows, 3 · 10 pairs, one optimum."""
    p = convoy(5, 3)
    assert p.n_zones == 3 and p.n_conflicts == 30
    r = measure(5, 3, 1)
    assert (r["consecutive_rows"], r["all_pairs_rows"]) == (12, 30)
    assert r["consecutive_objective_s"] == pytest.approx(r["all_pairs_objective_s"], rel=1e-9)
    assert r["verified"]


def test_main_writes_the_table(tmp_path, capsys):
    out = tmp_path / "zones.md"
    main(["--agvs", "3", "--places", "2", "--repeats", "1", "--out", str(out)])
    text = out.read_text()
    assert "| 3 | 2 | 6 | 6 | 4 / 6 |" in text and "| yes |" in text
