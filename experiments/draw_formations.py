"""Draw every built-in formation (slots, A_FM edges, the goal as a red cross) to docs/img/formations.png.

.venv/bin/python experiments/draw_formations.py [OUT.png]
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from formation.evaluation.plots import plot_formation  # noqa: E402
from formation.task.shapes import BUILTIN_SHAPES, make_formation  # noqa: E402

SHAPES = [(name, None) for name in BUILTIN_SHAPES] + [("v", 7), ("x", 9)]


def main() -> None:
    fig, axes = plt.subplots(2, 4, figsize=(14, 7))
    for ax, (name, n) in zip(axes.flat, SHAPES):
        plot_formation(make_formation(name, n), ax)
    fig.tight_layout()
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "docs" / "formations.png"
    fig.savefig(out, dpi=100)
    print(out)


if __name__ == "__main__":
    main()
