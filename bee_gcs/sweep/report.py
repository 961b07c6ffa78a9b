"""A sweep's report: summary.md (tables, the paper's claims), box plots and LevyWeight heat maps."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless, as bee_gcs.report

import matplotlib.pyplot as plt
import numpy as np
import pyarrow as pa

from bee_gcs.sweep.claims import LEVY, baseline_claims, levy_claims
from bee_gcs.sweep.runs import PARAM_PREFIX
from bee_gcs.sweep.stats import (
    COVER,
    PLACE,
    Group,
    groups,
    is_failure,
    metric_of,
    parameter_paths,
    source_of,
)

REPORT_DIR = "report"
_GOALS = {COVER: "covered every hotspot", PLACE: "placed a sensor at every real hotspot"}
# The paper's Figure: coverage heat maps at these LevyWeights.
HEATMAP_WEIGHTS = (1.5, 2.0, 2.5, 3.0)
_PNG_METADATA = {"Software": None}  # no matplotlib version in the file: same table, same bytes


def write_report(table: pa.Table, out_dir: Path) -> Path:
    """Write OUT/report/ for `table`; returns the path of summary.md."""
    rows = table.to_pylist()
    report = out_dir / REPORT_DIR
    report.mkdir(parents=True, exist_ok=True)
    metric = metric_of(rows)
    found = groups(rows, metric)
    figures = [*box_plots(rows, found, report)]
    heat = heatmaps(rows, report / "levy_weight_heatmaps.png")
    if heat is not None:
        figures.append(heat)
    lines = summary(rows, found, metric)
    lines += ["", "## Figures", "", *(f"![{p.stem}]({p.name})" for p in figures)]
    path = report / "summary.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def summary(
    rows: Sequence[Mapping[str, Any]], found: Sequence[Group], metric: str = COVER
) -> list[str]:
    """The Markdown summary: what was run, one line per group, the claims the runs can test."""
    studies = sorted({str(r["study"]) for r in rows})
    versions = sorted({str(r["bee_gcs_version"]) for r in rows})
    lines = [
        f"# Sweep {', '.join(studies)}",
        "",
        f"{len(rows)} runs (bee-gcs {', '.join(versions)}). *completed*: runs that"
        f" {_GOALS[metric]}; *steps* (`{metric}`): over the completed runs, the median, its"
        " inter-quartile"
        " range and a 95 % percentile-bootstrap confidence interval of the median"
        " (2,000 resamples, seed 0).",
        "",
        *group_table(found),
    ]
    claims = levy_claims(found) + baseline_claims(found) if metric == COVER else []
    if claims:
        lines += ["", "## The paper's claims", "", *claims]
    return lines + failures(rows)


def failures(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """A section listing every run that failed or timed out, with its error."""
    bad = sorted((r for r in rows if is_failure(r)), key=lambda r: str(r["key"]))
    if not bad:
        return []
    timed_out = sum(r.get("status") == "timeout" for r in bad)
    lines = [
        "",
        f"## Failed runs ({len(bad)}, {timed_out} timed out)",
        "",
        "Counted in *failed*, left out of every median; `--resume` runs them again.",
        "",
        "| key | missions | algorithm | seed | status | error |",
        "|---|---|---|---|---|---|",
    ]
    for r in bad:
        error = str(r.get("error") or "").replace("|", "\\|").replace("\n", " ")
        cells = [r["key"], source_of(r), r["algorithm"], r["seed"], r["status"], error[:200]]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return lines


def group_table(found: Sequence[Group]) -> list[str]:
    paths = [p for p, _ in found[0].values] if found else []
    # Only a study with failed runs has the column: a clean report reads as it did.
    show_failed = any(g.failed for g in found)
    head = [
        "missions",
        "algorithm",
        *paths,
        "completed",
        *(["failed"] if show_failed else []),
        "median steps",
        "IQR",
        "95 % CI",
        "median s",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in found:
        s = g.spread
        cells = [
            g.source,
            g.algorithm,
            *(_value(v) for _, v in g.values),
            f"{g.completed}/{g.runs}",
            *([str(g.failed)] if show_failed else []),
        ]
        if s is None:
            cells += ["—", "—", "—", "—"]
        else:
            cells += [
                f"{s.median:g}",
                f"{s.q1:g}..{s.q3:g}",
                f"{s.ci_low:g}..{s.ci_high:g}",
                f"{float(np.median(g.times_s)):.1f}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _value(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def box_plots(rows: Sequence[Mapping[str, Any]], found: Sequence[Group], out: Path) -> list[Path]:
    """Steps to cover all per value of each varied parameter (per algorithm without one)."""
    paths = parameter_paths(rows)
    written = []
    axes_of: list[str | None] = [*paths] or [None]
    for path in axes_of:
        panels = list(dict.fromkeys((g.source, g.algorithm if path else "") for g in found))
        fig, axes = plt.subplots(
            1, len(panels), figsize=(4.6 * len(panels), 3.8), squeeze=False, dpi=100
        )
        for ax, (source, algorithm) in zip(axes[0], panels, strict=True):
            members = [
                g for g in found if g.source == source and (not path or g.algorithm == algorithm)
            ]
            labels = [_value(g.value(path)) if path else g.algorithm for g in members]
            ax.boxplot([[float(v) for v in g.steps] or [np.nan] for g in members], showfliers=True)
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=0 if path else 60)
            ax.set_title(f"{source}: {algorithm}" if path else source, fontsize=9)
            ax.set_xlabel(path or "algorithm")
            ax.set_ylabel("steps (completed runs)")
        fig.tight_layout()
        name = f"box_{path or 'algorithms'}.png".replace("/", "_")
        fig.savefig(out / name, metadata=_PNG_METADATA)
        plt.close(fig)
        written.append(out / name)
    return written


def heatmaps(rows: Sequence[Mapping[str, Any]], out: Path) -> Path | None:
    """The paper's four-panel figure: visits summed over every run at each of four LevyWeights."""
    kept = [
        r for r in rows if r.get("visits") is not None and r.get(PARAM_PREFIX + LEVY) is not None
    ]
    if not kept:
        return None
    source = source_of(kept[0])
    kept = [r for r in kept if source_of(r) == source]
    weights = sorted({float(r[PARAM_PREFIX + LEVY]) for r in kept})
    paper = [w for w in HEATMAP_WEIGHTS if w in weights]
    shown = paper if len(paper) == len(HEATMAP_WEIGHTS) else weights[: len(HEATMAP_WEIGHTS)]
    fig, axes = plt.subplots(1, len(shown), figsize=(4.2 * len(shown), 4.4), squeeze=False)
    for ax, weight in zip(axes[0], shown, strict=True):
        runs = [r for r in kept if float(r[PARAM_PREFIX + LEVY]) == weight]
        shape = (int(runs[0]["grid_y"]), int(runs[0]["grid_x"]))  # as CoverageState.visits
        visits = np.sum([np.asarray(r["visits"]).reshape(shape) for r in runs], axis=0)
        image = ax.imshow(np.log1p(visits), origin="lower", cmap="inferno")
        ax.set_title(f"LevyWeight {weight:g} ({len(runs)} runs)")
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(image, ax=ax, fraction=0.046, pad=0.02, label="log(1 + visits)")
    fig.suptitle(f"coverage heat maps, {source}, summed over all seeds")
    fig.tight_layout()
    fig.savefig(out, dpi=110, metadata=_PNG_METADATA)
    plt.close(fig)
    return out
