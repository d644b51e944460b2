"""Claimed orderings of a grid and their verdicts: paired differences over seeds.

See docs/ablation.md, "Orderings".

A grid may list the orderings its paper claims::

    orderings:
      metric: 7-Mean                                  # default metric (results.csv column)
      claims:
        - {claim: BEV processing matters, better: BEV, worse: Img}
        - {claim: the full method is best, better: Img+BEV+Temp, worse: [Img, BEV, Img+Temp]}
        - {claim: more frames help, better: "Img+BEV+Temp @ frames=5", worse: "Img+BEV+Temp @ frames=1"}
        - {claim: objects need the image branch, better: BEV+Img, worse: BEV, metric: iou/car}

A side is a row name, or ``row @ sweep=x`` for a sweep point of that row. For every pair (better, worse) the
difference of the metric is taken per seed (the same seed of both sides: paired), and the verdict follows from
its mean ``m``, sample std ``s`` over the ``n`` common seeds and Student's t at 95 % (two-sided):
**holds** when ``m - t * s / sqrt(n) > 0``, **reversed** when ``m + t * s / sqrt(n) < 0``, else **not
resolved**. A claim with several ``worse`` sides holds when every pair holds, is reversed when any pair is,
and is otherwise not resolved.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

T_975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}
"""Student's t quantile 0.975 by degrees of freedom (n - 1); 1.96 from 10 on (within 6 % from 10)."""

VERDICTS = ("holds", "reversed", "not resolved")


class OrderingError(ValueError):
    """An ordering of a grid file that cannot be evaluated (names the claim and the field)."""


@dataclass(frozen=True)
class Claim:
    """An ordering the paper claims: ``better`` beats every one of ``worse`` on ``metric``."""

    claim: str
    better: str
    worse: tuple[str, ...]
    metric: str


@dataclass(frozen=True)
class PairResult:
    """One pair (better, worse) of a claim: the metric's paired differences over the common seeds."""

    better: str
    worse: str
    differences: tuple[float, ...]
    """Per common seed, in the metric's units (IoU fractions)."""
    seeds: tuple[int, ...]

    @property
    def mean(self) -> float | None:
        """The mean difference (better - worse), in IoU fractions; None without a common seed."""
        return statistics.fmean(self.differences) if self.differences else None

    @property
    def std(self) -> float | None:
        """The sample standard deviation of the differences; None with fewer than 2 common seeds."""
        return statistics.stdev(self.differences) if len(self.differences) > 1 else None

    @property
    def verdict(self) -> str:
        """``holds``, ``reversed`` or ``not resolved``: the 95 % t interval of the mean against 0."""
        n = len(self.differences)
        if n < 2:
            return "not resolved"
        half = T_975.get(n - 1, 1.96) * self.std / math.sqrt(n)
        if self.mean - half > 0:
            return "holds"
        if self.mean + half < 0:
            return "reversed"
        return "not resolved"


@dataclass(frozen=True)
class ClaimResult:
    """A claim and the result of each of its pairs (one per ``worse`` side)."""

    claim: Claim
    pairs: tuple[PairResult, ...]

    @property
    def verdict(self) -> str:
        """``holds`` when every pair holds, ``reversed`` when any pair is, else ``not resolved``."""
        verdicts = [p.verdict for p in self.pairs]
        if verdicts and all(v == "holds" for v in verdicts):
            return "holds"
        if "reversed" in verdicts:
            return "reversed"
        return "not resolved"


def parse_claims(raw: Any, where: str) -> tuple[Claim, ...]:
    """The ``orderings`` section of a grid file (see the module docstring); errors name ``where``."""
    if raw is None:
        return ()
    if not isinstance(raw, Mapping) or set(raw) - {"metric", "claims"} or "claims" not in raw:
        raise OrderingError(f"{where}: orderings must be {{metric: ..., claims: [...]}}")
    default_metric = str(raw.get("metric", "mean"))
    claims = []
    for i, item in enumerate(raw["claims"] or []):
        if (
            not isinstance(item, Mapping)
            or not {"better", "worse"} <= set(item)
            or set(item)
            - {
                "claim",
                "better",
                "worse",
                "metric",
            }
        ):
            raise OrderingError(
                f"{where}: orderings.claims[{i}] needs better and worse (claim, metric optional)"
            )
        worse = item["worse"]
        worse = tuple(str(w) for w in (worse if isinstance(worse, list) else [worse]))
        if not worse:
            raise OrderingError(f"{where}: orderings.claims[{i}].worse is empty")
        better = str(item["better"])
        name = str(item.get("claim") or f"{better} > {', '.join(worse)}")
        claims.append(Claim(name, better, worse, str(item.get("metric", default_metric))))
    return tuple(claims)


def split_side(side: str) -> tuple[str, str | None, float | None]:
    """``"row @ sweep=x"`` -> ``(row, sweep, x)``; a plain row name -> ``(row, None, None)``."""
    if "@" not in side:
        return side.strip(), None, None
    row, _, point = side.partition("@")
    sweep, eq, x = point.strip().partition("=")
    if not eq:
        raise OrderingError(f"ordering side {side!r}: expected 'row @ sweep=x'")
    try:
        return row.strip(), sweep.strip(), float(x)
    except ValueError as err:
        raise OrderingError(f"ordering side {side!r}: x must be a number") from err


def side_values(
    side: str, metric: str, records: Sequence[Mapping], sweeps: Sequence[Mapping]
) -> dict[int, float]:
    """``{seed: value}`` of one side's metric over the finished runs (or sweep points) of the grid."""
    row, sweep, x = split_side(side)
    pool = records if sweep is None else [r for r in sweeps if r.get("sweep") == sweep and r.get("x") == x]
    out = {}
    for r in pool:
        if r.get("row") == row and r.get("status") == "done" and r.get(metric) is not None:
            value = r[metric]
            if not (isinstance(value, float) and math.isnan(value)):
                out[int(r["seed"])] = float(value)
    return out


def evaluate(
    claims: Sequence[Claim], records: Sequence[Mapping], sweeps: Sequence[Mapping] = ()
) -> list[ClaimResult]:
    """Every claim's paired differences and verdicts."""
    results = []
    for claim in claims:
        better = side_values(claim.better, claim.metric, records, sweeps)
        pairs = []
        for worse_side in claim.worse:
            worse = side_values(worse_side, claim.metric, records, sweeps)
            seeds = tuple(sorted(set(better) & set(worse)))
            pairs.append(
                PairResult(claim.better, worse_side, tuple(better[s] - worse[s] for s in seeds), seeds)
            )
        results.append(ClaimResult(claim, tuple(pairs)))
    return results


def _points(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:+.1f}"


def orderings_table(results: Sequence[ClaimResult]) -> str:
    """A markdown table of the claims' verdicts, one line per pair.

    Columns: claim, pair, metric, paired difference (points, mean ± std over seeds), seeds, verdict.
    """
    lines = [
        "| claim | pair | metric | difference [points] | seeds | verdict |",
        "|:--|:--|:--|--:|:-:|:--|",
    ]
    for result in results:
        for i, pair in enumerate(result.pairs):
            std = "" if pair.std is None else f" ± {100 * pair.std:.1f}"
            verdict = pair.verdict if len(result.pairs) == 1 else f"{pair.verdict}"
            name = result.claim.claim if i == 0 else ""
            lines.append(
                f"| {name} | {pair.better} − {pair.worse} | {result.claim.metric} "
                f"| {_points(pair.mean)}{std} | {len(pair.seeds)} | {verdict} |"
            )
        if len(result.pairs) > 1:
            lines.append(f"| | (all pairs) | | | | **{result.verdict}** |")
    return "\n".join(lines)


def orderings_records(results: Sequence[ClaimResult]) -> list[dict]:
    """One CSV record per pair (orderings.csv)."""
    out = []
    for result in results:
        for pair in result.pairs:
            out.append(
                {
                    "claim": result.claim.claim,
                    "better": pair.better,
                    "worse": pair.worse,
                    "metric": result.claim.metric,
                    "mean_difference": pair.mean,
                    "std_difference": pair.std,
                    "seeds": " ".join(map(str, pair.seeds)),
                    "differences": " ".join(f"{d:.6g}" for d in pair.differences),
                    "verdict": pair.verdict,
                    "claim_verdict": result.verdict,
                }
            )
    return out


__all__ = [
    "VERDICTS",
    "Claim",
    "ClaimResult",
    "OrderingError",
    "PairResult",
    "evaluate",
    "orderings_records",
    "orderings_table",
    "parse_claims",
]
