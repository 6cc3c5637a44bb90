"""The table over several evaluated runs: each row named by what its run changed, seeds of one configuration grouped.

A sweep (``python train.py -m formation=v,x ...``) is a folder of runs that differ in their overrides; a
``run.seeds=K`` run or a sweep over ``seed`` holds seeds of one configuration. ``evaluate.py`` on such a folder
writes ``comparison.md``: one row per evaluated checkpoint, named by its run's overrides (``formation=x
formation.n_agents=5``) and seed, then one row per configuration with the IQM over its seeds, the 95 % CI and
the worst seed. Runs of different overrides are never pooled.
"""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import OmegaConf

from formation.evaluation.metrics import iqm_ci

__all__ = ["swept_overrides", "comparison_table", "AGGREGATED_METRICS"]

#: what the per-configuration rows aggregate (a VMAS scenario of its own has only its return)
AGGREGATED_METRICS = ("success", "collisions", "final_worst_error")
#: overrides that do not make another configuration: the seed, seed stacking, the run's threads and paths
_NOT_A_CONFIGURATION = ("seed=", "run.seeds=", "run.threads=", "run.progress=", "hydra.", "resume=")


def swept_overrides(run_dir: Path) -> tuple[str, ...]:
    """The command-line overrides that make ``run_dir``'s configuration (its ``.hydra/overrides.yaml``, or its
    stacked run's for a member ``seed_<k>/``), the seed and bookkeeping left out."""
    for folder in (run_dir, run_dir.parent):
        record = folder / ".hydra" / "overrides.yaml"
        if record.is_file():
            overrides = [str(o) for o in OmegaConf.load(record)]
            return tuple(o for o in overrides if not o.lstrip("+~").startswith(_NOT_A_CONFIGURATION))
    return ()


def _names(configurations: list[tuple[str, ...]]) -> tuple[list[str], list[str]]:
    """Each configuration's name (the overrides that tell it from the others: what was swept) and the overrides
    that every configuration shares."""
    shared = [o for o in configurations[0] if all(o in c for c in configurations)] if len(set(configurations)) > 1 else []
    return [" ".join(o for o in c if o not in shared) or "defaults" for c in configurations], shared


def _cell(summary: dict, metric: str) -> str:
    s = summary[metric]
    return f"{s['mean']:.3g} [{s['ci_low']:.3g}, {s['ci_high']:.3g}]"


def comparison_table(rows: list[tuple[tuple[str, ...], int, dict[str, dict[str, float]]]]) -> str:
    """Markdown of ``rows`` = ``(overrides, seed, summary)``: every run (mean [95 % CI over episodes]), then
    every configuration over its seeds (IQM [95 % CI over seeds], worst seed), each named by what was swept."""
    labels, shared = _names([overrides for overrides, _, _ in rows])
    names = [n for n in AGGREGATED_METRICS if n in rows[0][2]] or ["episode_return"]
    lines = [f"Every run: {' '.join(shared)}", ""] if shared else []
    lines += ["| configuration | seed | " + " | ".join(names) + " |", "|---|---:|" + "---:|" * len(names)]
    lines += [f"| {label} | {seed} | " + " | ".join(_cell(summary, n) for n in names) + " |" for label, (_, seed, summary) in zip(labels, rows)]
    groups: dict[str, list[dict]] = {}
    for label, (_, _, summary) in zip(labels, rows):
        groups.setdefault(label, []).append(summary)
    lines += [
        "",
        "Over seeds of each configuration (IQM [95 % CI over seeds], worst seed; one seed: its mean):",
        "",
        "| configuration | seeds | " + " | ".join(names) + " |",
        "|---|---:|" + "---:|" * len(names),
    ]
    for label, summaries in groups.items():
        cells = []
        for metric in names:
            values = torch.tensor([s[metric]["mean"] for s in summaries], dtype=torch.float64)
            if len(values) == 1:
                cells.append(f"{values.item():.3g}")
                continue
            mid, low, high = iqm_ci(values)
            worst = values.min() if metric in ("success", "episode_return") else values.max()
            cells.append(f"{mid:.3g} [{low:.3g}, {high:.3g}], worst {worst:.3g}")
        lines.append(f"| {label} | {len(summaries)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
