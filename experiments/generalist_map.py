"""Where one generalist succeeds: strict success of each seed's final policy on every shape x N,
the sizes it trained on (3-12) and beyond (15, 20), drawn as a map. Prints the Markdown table.

    .venv/bin/python experiments/generalist_map.py outputs/generalist_v3_seeds3 --out docs/img/generalist_map.png

Each cell: the mean over seeds of `seed_<k>/checkpoints/last.pt` on the team's own `--episodes`
seeded episodes (eval seed 12345, the generalist's `env.max_steps`, no random roles).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from generalist_scaling import members, team_player  # noqa: E402  (this folder)

from formation.cli.store import register_configs  # noqa: E402
from formation.runs.checkpoint import load_checkpoint  # noqa: E402
from formation.task.shapes import BUILTIN_SHAPES  # noqa: E402

SHAPES = ("v", "x", "diamond", "line", "circle", "grid")
SIZES = (*range(3, 13), 15, 20)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--eval-seed", type=int, default=12345)
    parser.add_argument("--out", type=Path, default=Path("docs/img/generalist_map.png"))
    parser.add_argument("--shapes", nargs="+", default=list(SHAPES), help="rows of the map (default: every built-in shape)")
    parser.add_argument("--sizes", nargs="+", type=int, default=list(SIZES), help="columns of the map")
    args = parser.parse_args()
    shapes, sizes = args.shapes, args.sizes
    register_configs()
    torch.set_num_threads(1)
    states = [load_checkpoint(m / "checkpoints" / "last.pt") for m in members(args.run)]
    success = torch.full((len(shapes), len(sizes)), float("nan"))
    for i, shape in enumerate(shapes):
        for j, n in enumerate(sizes):
            if not BUILTIN_SHAPES[shape].accepts(n):
                continue
            play = team_player(states[0]["config"], f"formation={shape} formation.n_agents={n}", args.episodes, args.eval_seed)
            per_seed = [play(state) for state in states]
            success[i, j] = sum(per_seed) / len(per_seed)
            print(f"{shape}-{n}: " + " / ".join(f"{100 * s:.1f}" for s in per_seed), flush=True)

    fig, ax = plt.subplots(figsize=(8.5, 3.6))
    image = ax.imshow(success.numpy(), vmin=0, vmax=1, cmap="viridis", aspect="auto")
    for i in range(len(shapes)):
        for j in range(len(sizes)):
            if not torch.isnan(success[i, j]):
                ax.text(j, i, f"{100 * success[i, j]:.0f}", ha="center", va="center", fontsize=7, color="white" if success[i, j] < 0.6 else "black")
    ax.set_xticks(range(len(sizes)), [str(n) for n in sizes])
    ax.set_yticks(range(len(shapes)), shapes)
    trained = [j for j, n in enumerate(sizes) if n <= 12]
    if trained and len(trained) < len(sizes):
        ax.axvline(trained[-1] + 0.5, color="white", lw=2)  # trained on 3-12 | held out
    ax.set_xlabel("agents N (right of the line: sizes it never trained on)")
    ax.set_title(f"{args.run.name}: strict success of the final policy, mean of {len(states)} seeds, {args.episodes} episodes", fontsize=9)
    fig.colorbar(image, ax=ax, fraction=0.03)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    header = "| shape | " + " | ".join(str(n) for n in sizes) + " |\n|---|" + "---:|" * len(sizes)
    lines = [f"| {shape} | " + " | ".join("" if torch.isnan(v) else f"{100 * v:.0f}" for v in row) + " |" for shape, row in zip(shapes, success)]
    print(header + "\n" + "\n".join(lines))
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
