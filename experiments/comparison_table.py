"""Markdown table of RL vs classical vs random from evaluate.py's metrics.json files.

    .venv/bin/python experiments/comparison_table.py outputs/team_grid/v-3/seed_0 outputs/team_grid/x-5/seed_0

For each run directory, reads <run>/eval/{rl,classical,random}/metrics.json (written by
`python evaluate.py eval.run=<run> eval.policy=<policy>`).
"""

import json
import sys
from pathlib import Path

COLUMNS = ("success", "goal_reached", "final_formation_error", "collisions", "time_to_goal", "path_ratio")


def main(runs: list[str]) -> None:
    print("| formation | policy | " + " | ".join(COLUMNS) + " |")
    print("|---|---|" + "---:|" * len(COLUMNS))
    for run in runs:
        for policy in ("rl", "classical", "random"):
            file = Path(run) / "eval" / policy / "metrics.json"
            if not file.is_file():
                continue
            data = json.loads(file.read_text())
            f = data["config"]["formation"]
            s = data["summary"]
            cells = [f"{s[c]['mean']:.3g} [{s[c]['ci_low']:.3g}, {s[c]['ci_high']:.3g}]" for c in COLUMNS]
            print(f"| {f['name']}-{f['n_agents']} | {policy} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
