"""The paper's claims, each checked against the groups of a results table that can test it.

A claim whose runs are not in the table is left out, not guessed at.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from bee_gcs.sweep.stats import Group

LEVY = "algorithm.levy_weight"
PAPER = "paper-20-hotspots"
ADVERSARIAL = "paper-adversarial"
# The paper: LevyWeight 5 took 351 s against 228 s at 3.
PAPER_SLOWDOWN = 350.9228 / 227.5006


def _median(group: Group | None) -> float:
    return group.spread.median if group is not None and group.spread is not None else math.inf


def _fmt(group: Group) -> str:
    s = group.spread
    if s is None:
        return f"0/{group.runs} completed"
    return (
        f"{s.median:g} steps (95 % CI {s.ci_low:g}..{s.ci_high:g}; {group.completed}/{group.runs})"
    )


def levy_claims(groups: Sequence[Group]) -> list[str]:
    """'LevyWeight 3 is best' and 'LevyWeight 5 is much slower', per mission studied."""
    lines = []
    for source in dict.fromkeys(g.source for g in groups):
        by_weight = {
            float(g.value(LEVY)): g
            for g in groups
            if g.source == source and g.algorithm == "abc-levy" and g.value(LEVY) is not None
        }
        if 3.0 not in by_weight:
            continue
        done = {w: g for w, g in by_weight.items() if g.spread is not None}
        best = min(done, key=lambda w: _median(done[w])) if done else math.nan
        at3 = by_weight[3.0]
        if best == 3.0:
            verdict = "holds"
        elif done and at3.spread is not None and at3.spread.ci_low <= _median(done[best]):
            verdict = "does not hold (3 is not the best median, though within the best's noise)"
        else:
            verdict = "does not hold"
        best_text = _fmt(done[best]) if done else "no run completed"
        lines.append(
            f"- *LevyWeight 3 is best* ({source}, abc-levy): {verdict}. Best median at"
            f" {best:g}: {best_text}; at 3: {_fmt(at3)}."
        )
        if 5.0 in by_weight:
            ratio = _median(by_weight[5.0]) / _median(at3)
            held = "holds" if ratio >= 1.2 else "does not hold"
            lines.append(
                f"- *LevyWeight 5 is much slower than 3* ({source}; the paper: x"
                f"{PAPER_SLOWDOWN:.2f}): {held}, x{ratio:.2f} here (at 5: {_fmt(by_weight[5.0])})."
            )
    return lines


def baseline_claims(groups: Sequence[Group]) -> list[str]:
    """'Standard ABC and PSO get stuck on the adversarial case'; 'PSO-Levy performs poorly'."""
    plain = {(g.source, g.algorithm): g for g in groups if not g.values}
    lines = []
    reference = plain.get((ADVERSARIAL, "abc-levy"))
    if reference is not None and all((ADVERSARIAL, a) in plain for a in ("abc", "pso")):
        verdicts = []
        for algorithm in ("abc", "pso"):
            g = plain[(ADVERSARIAL, algorithm)]
            ratio = _median(g) / _median(reference)
            if g.completed < g.runs / 2:
                verdicts.append(f"{algorithm} stuck ({g.completed}/{g.runs} covered all)")
            else:
                pace = "slow" if ratio > 2 else "not stuck"
                verdicts.append(
                    f"{algorithm} {pace} ({g.completed}/{g.runs} covered all,"
                    f" x{ratio:.1f} abc-levy's median)"
                )
        stuck = sum(" stuck " in v for v in verdicts)
        held = ["does not hold", "holds in part", "holds"][stuck]
        lines.append(
            f"- *Standard ABC and PSO get stuck on the adversarial case*: {held}:"
            f" {'; '.join(verdicts)}."
        )
    pso_levy, abc_levy = plain.get((PAPER, "pso-levy")), plain.get((PAPER, "abc-levy"))
    if pso_levy is not None and abc_levy is not None:
        poor = pso_levy.completed < pso_levy.runs / 2 or _median(pso_levy) > 1.2 * _median(abc_levy)
        lines.append(
            f"- *PSO-Levy performs poorly* ({PAPER}): {'holds' if poor else 'does not hold'}"
            f" (pso-levy {_fmt(pso_levy)}; abc-levy {_fmt(abc_levy)})."
        )
    return lines
