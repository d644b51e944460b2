"""Claimed orderings: paired differences per seed, the t-based verdicts by hand, sweep sides, grid errors."""

from __future__ import annotations

import math

import pytest

from bevlab.ablation.orderings import (
    Claim,
    OrderingError,
    evaluate,
    orderings_records,
    orderings_table,
    parse_claims,
)


def rec(row, seed, value, status="done"):
    return {"row": row, "seed": seed, "status": status, "7-Mean": value}


RECORDS = [
    rec("Img", 0, 0.40), rec("Img", 1, 0.50), rec("Img", 2, 0.45),
    rec("BEV", 0, 0.44), rec("BEV", 1, 0.55), rec("BEV", 2, 0.48),  # +4, +5, +3: holds
    rec("Noisy", 0, 0.50), rec("Noisy", 1, 0.40), rec("Noisy", 2, 0.47),  # +10, -10, +2: not resolved
    rec("Worse", 0, 0.30), rec("Worse", 1, 0.41), rec("Worse", 2, 0.30, status="failed (fit)"),
]  # fmt: skip


def test_paired_differences_and_verdicts_by_hand():
    claims = (
        Claim("BEV matters", "BEV", ("Img",), "7-Mean"),
        Claim("noisy", "Noisy", ("Img",), "7-Mean"),
        Claim("reversed", "Worse", ("Img",), "7-Mean"),
    )
    bev, noisy, worse = evaluate(claims, RECORDS)
    assert bev.pairs[0].differences == pytest.approx((0.04, 0.05, 0.03))
    # mean 0.04, std 0.01, t(2) = 4.303: half-width 0.0248 < 0.04 -> holds
    assert bev.pairs[0].mean == pytest.approx(0.04) and bev.pairs[0].std == pytest.approx(0.01)
    assert bev.verdict == "holds"
    assert noisy.verdict == "not resolved"
    # a failed run is left out: seeds 0 and 1 only (-0.10, -0.09), t(1) = 12.7 * 0.00707 / sqrt 2 = 0.0635
    assert worse.pairs[0].seeds == (0, 1) and worse.verdict == "reversed"


def test_a_claim_against_several_rows_holds_only_when_every_pair_does():
    best = Claim("BEV best", "BEV", ("Img", "Noisy"), "7-Mean")
    (result,) = evaluate([best], RECORDS)
    assert [p.verdict for p in result.pairs] == ["holds", "not resolved"] and result.verdict == "not resolved"
    table = orderings_table([result])
    assert "| BEV best | BEV − Img | 7-Mean | +4.0 ± 1.0 | 3 | holds |" in table
    assert "**not resolved**" in table
    (first, second) = orderings_records([result])
    assert first["claim_verdict"] == "not resolved" and first["seeds"] == "0 1 2"
    assert math.isclose(first["mean_difference"], 0.04)


def test_sweep_points_are_sides():
    sweeps = [
        {"row": "Full", "seed": s, "sweep": "frames", "x": x, "status": "done", "7-Mean": v}
        for s, base in enumerate((0.40, 0.42, 0.41))
        for x, v in ((1.0, base), (5.0, base + 0.03 + 0.002 * s))
    ]
    claim = Claim("more frames", "Full @ frames=5", ("Full @ frames=1",), "7-Mean")
    (result,) = evaluate([claim], [], sweeps)
    assert result.pairs[0].differences == pytest.approx((0.03, 0.032, 0.034)) and result.verdict == "holds"


def test_parse_claims_and_its_errors():
    raw = {"metric": "7-Mean", "claims": [{"better": "A", "worse": ["B", "C"]}, {"better": "A", "worse": "B",
           "claim": "named", "metric": "iou/car"}]}  # fmt: skip
    first, second = parse_claims(raw, "grid g.yaml")
    assert first == Claim("A > B, C", "A", ("B", "C"), "7-Mean")
    assert second == Claim("named", "A", ("B",), "iou/car")
    assert parse_claims(None, "g") == ()
    for bad in ({"claims": [{"better": "A"}]}, {"metric": "x"}, {"claims": [{"better": "A", "worse": []}]}):
        with pytest.raises(OrderingError, match="grid g.yaml"):
            parse_claims(bad, "grid g.yaml")


def test_grid_orderings_name_existing_rows_and_sweeps(tmp_path):
    import yaml

    from bevlab.ablation import GridError, load_grid

    (tmp_path / "base.yaml").write_text("{}\n")
    grid = {"base": ["base.yaml"], "rows": [{"name": "A"}, {"name": "B"}],
            "orderings": {"metric": "mean", "claims": [{"better": "A", "worse": "B"}]}}  # fmt: skip
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(grid))
    assert load_grid(path).orderings[0].better == "A"
    grid["orderings"]["claims"] = [{"better": "A", "worse": "C"}]
    path.write_text(yaml.safe_dump(grid))
    with pytest.raises(GridError, match="no row 'C'"):
        load_grid(path)
    grid["orderings"]["claims"] = [{"better": "A @ frames=5", "worse": "B"}]
    path.write_text(yaml.safe_dump(grid))
    with pytest.raises(GridError, match="no sweep 'frames'"):
        load_grid(path)
