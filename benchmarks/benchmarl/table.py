"""The side-by-side table of ``compare.sh``'s runs, and our runs' ``result.json``.

    python benchmarks/benchmarl/table.py outputs/peers                  # markdown table of every result.json
    python benchmarks/benchmarl/table.py --result-of RUN ALGO SEED      # (our venv) RUN's result.json

A result: frames, wall seconds, frames/s and the final policy's evaluation. Ours are read from the
run's ``last.pt`` counters and ``evaluate.py``'s ``eval/final/metrics.json`` (formation: the same 1,000
seeded episodes the BenchMARL side is evaluated on; navigation: 200 episodes of seed 2024 on each side,
drawn by each side's own VMAS env, so the same distribution but not the same episodes).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
from pathlib import Path

COLUMNS = (
    "task",
    "side",
    "algorithm",
    "settings",
    "seed",
    "frames (M)",
    "wall (min)",
    "frames/s",
    "final eval return",
    "strict success",
    "collisions / episode",
    "note",
)


def our_result(run: Path, algorithm: str, seed: int) -> dict:
    """``result.json`` of our run ``run``: what ``peers.py`` writes for BenchMARL's, from our files (the task
    from the run's ``env.scenario``: ``navigation`` for ``env=navigation``, else our formation task)."""
    import torch

    counters = torch.load(run / "checkpoints" / "last.pt", weights_only=True, map_location="cpu")["counters"]
    saved = json.loads((run / "eval" / "final" / "metrics.json").read_text())
    summary = saved["summary"]
    scenario = saved["config"]["env"].get("scenario", "formation")
    wall = counters["minutes"] * 60
    means = {name: values["mean"] for name, values in summary.items()}
    result = {
        "side": "ours",
        "task": scenario,
        "algorithm": algorithm,
        "settings": "ours",
        "seed": seed,
        "frames": counters["frames"],
        "wall_s": wall,
        "frames_per_s": counters["frames"] / wall,
        "threads": 1,
        "cpu": cpu_name(),
        "episodes": summary["episode_return"]["n"],
        "eval_return": means.pop("episode_return"),
        **means,
    }
    (run / "result.json").write_text(json.dumps(result, indent=2))
    return result


def cpu_name() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def _cell(value) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "—"
        return f"{value:.3g}" if abs(value) < 1000 else f"{value:,.0f}"
    return str(value)


def table(root: Path) -> str:
    """One markdown row per ``result.json`` under ``root``, formation first, then navigation."""
    results = [json.loads(p.read_text()) for p in sorted(root.glob("*/result.json"))]
    order = {"formation": 0, "navigation": 1}
    results.sort(key=lambda r: (order.get(r["task"], 2), -round(r["frames"], -5), r["side"] != "ours", r["algorithm"], r["settings"], r["seed"]))
    rows = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * 5 + "---:|" * (len(COLUMNS) - 6) + "---|"]
    for r in results:
        cells = [
            r["task"],
            r["side"],
            r["algorithm"],
            r["settings"],
            r["seed"],
            round(r["frames"] / 1e6, 2),
            r["wall_s"] / 60,
            r["frames_per_s"],
            r["eval_return"],
            r.get("success", float("nan")),
            r.get("collisions", float("nan")),
            r.get("note", ""),
        ]
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    cpus = sorted({r.get("cpu", "?") for r in results})
    return "\n".join(rows) + f"\n\nCPU: {', '.join(cpus)}; one thread per run.\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("root", nargs="?", type=Path)
    parser.add_argument("--result-of", nargs=3, metavar=("RUN", "ALGO", "SEED"))
    args = parser.parse_args()
    if args.result_of:
        run, algorithm, seed = args.result_of
        print(json.dumps(our_result(Path(run), algorithm, int(seed))))
    elif args.root:
        text = table(args.root)
        (args.root / "table.md").write_text(text)
        print(text)
    else:
        parser.error("give a root folder of results, or --result-of RUN ALGO SEED")


if __name__ == "__main__":
    main()
