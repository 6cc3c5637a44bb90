"""The model card of a shipped policy: its scenarios evaluated, ``policies/<name>/card.json`` and ``card.md`` written.

    .venv/bin/python -m formation.deploy.policies outputs/generalist/seed_0/checkpoints/last.pt --name generalist
    .venv/bin/python experiments/model_card.py generalist --run outputs/generalist [--episodes 1000]

The scenarios that issue 37 sets a bar on (``TARGETS``: unseen sizes up to 50, unseen shapes, Fig. 7, >= 90 %) are
evaluated on every seed of the run as well (``python evaluate.py eval.checkpoint=<run>/seed_<k>/checkpoints/last.pt
<overrides> episodes=E``, called in this process), so the card says what the recipe gives (IQM and worst seed), not only
what its shipped seed does.

Each scenario is one ``python evaluate.py policy=<name> <overrides> episodes=E`` (the command in the card), on the
same seeded episodes as anyone who reruns it, in a process of its own: the card gives each row's peak memory, read
from the kernel, which an evaluation inside this process could not measure. The
scenarios that ``tests/test_policies.py`` replays on 100 episodes are evaluated on 100 as well, so that the test
holds the policy to numbers of its own card.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
import torch  # noqa: E402
from evaluation_memory import peak_rss  # noqa: E402  (benchmarks/: the peak memory of a child process)
from scenarios import CARD  # noqa: E402  (this folder)
from scenarios import SCENARIOS as ALL_SCENARIOS  # noqa: E402

from formation.deploy.policies import policies_root  # noqa: E402
from formation.evaluation.evaluate import evaluate  # noqa: E402
from formation.evaluation.metrics import iqm  # noqa: E402
from formation.runs.checkpoint import load_checkpoint, run_dir_of  # noqa: E402
from formation.runs.provenance import cpu_name, git_commit  # noqa: E402

#: (group, label, overrides): the trained teams, unseen sizes and shapes, scripted and failing agents, 100 agents
SCENARIOS = [(group, label, ALL_SCENARIOS[label]) for group, label in CARD]
CHOSEN_BEFORE = "chosen before any evaluation"  # how a shipped seed was chosen, unless --chosen (or the card) says otherwise
#: the scenarios tests/test_policies.py replays on 100 episodes
TESTED = ("diamond-10", "circle-30", "Fig. 7: diamond-10, agents 8, 9 non-cooperative")
#: issue 37's bar (>= 90 % strict) on these: unseen sizes up to 50, unseen shapes, the paper's Fig. 7; each seed of the run
TARGETS = (
    "v-15",
    "grid-16",
    "circle-20",
    "grid-25",
    "circle-30",
    "circle-50",
    "hexagon-7",
    "square-ring-8",
    "Fig. 7: diamond-10, agents 8, 9 non-cooperative",
)
TARGET = 0.90


def _summary(command: list[str], metrics: Path) -> tuple[dict, float, float]:
    peak_gib, seconds, code, errors = peak_rss(command)
    if code:
        raise SystemExit(f"error: {' '.join(command)} failed:\n{errors}")
    return json.loads(metrics.read_text())["summary"], seconds, peak_gib


def evaluate_member(checkpoint: Path, overrides: str, episodes: int) -> float:
    """One seed's final policy on a scenario, in this process (no peak memory is read of it): its strict success
    (written to its own ``eval/card/``, so that the run's own ``eval/rl`` stays)."""
    evaluate([f"eval.checkpoint={checkpoint}", *overrides.split(), f"episodes={episodes}", "eval.gif=false", "eval.name=card"])
    return json.loads((run_dir_of(checkpoint) / "eval" / "card" / "metrics.json").read_text())["summary"]["success"]["mean"]


def evaluate_row(name: str, overrides: str, episodes: int) -> dict:
    """One row of the card, in its own process (the card gives each row's peak memory, which only a process of its
    own measures): its summary, wall time and peak RSS."""
    with tempfile.TemporaryDirectory() as out:
        command = [
            sys.executable,
            "evaluate.py",
            f"policy={name}",
            *overrides.split(),
            f"episodes={episodes}",
            "eval.gif=false",
            f"hydra.run.dir={out}",
        ]
        summary, seconds, peak_gib = _summary(command, Path(out) / name / "metrics.json")
    return {
        "success": summary["success"]["mean"],
        "ci": [summary["success"]["ci_low"], summary["success"]["ci_high"]],
        "collisions": summary["collisions"]["mean"],
        "seconds": seconds,
        "peak_gib": peak_gib,
        "command": f"python evaluate.py policy={name} {overrides} episodes={episodes}",
    }


def run_summary(run: Path) -> dict:
    """What the training run measured: each seed's last-quarter hold (min over its last quarter / best) and its best."""
    import csv

    seeds = {}
    for member in sorted(run.glob("seed_*")):
        with (member / "logs" / "train" / "scalars" / "eval" / "success.csv").open() as file:
            rows = list(csv.reader(file))
        values = [float(r[1]) for r in rows]
        last = values[len(values) * 3 // 4 :]
        hold = min(last) / max(values) if max(values) > 0 else float("nan")
        seeds[member.name] = {"best": max(values), "last_quarter_min": min(last), "hold": hold, "final": values[-1]}
    return seeds


def over_the_seeds(run: Path, shipped: str, rows: list[dict], episodes: int, only, kept: dict) -> dict[str, dict[str, float]]:
    """``TARGETS``' success on every seed of ``run``: the shipped seed's from its card ``rows``, the others evaluated
    (those ``--only`` leaves out are kept from the card before)."""
    overrides = {label: o for _, label, o in SCENARIOS}
    shipped_rows = {r["label"]: r["success"] for r in rows}
    members = sorted(m.name for m in run.glob("seed_*") if (m / "checkpoints" / "last.pt").is_file())
    table = {}
    for label in TARGETS:
        if label not in shipped_rows:
            continue
        if only is not None and label not in only and label in kept:
            table[label] = kept[label]
            continue
        table[label] = {
            m: shipped_rows[label] if m == shipped else evaluate_member(run / m / "checkpoints" / "last.pt", overrides[label], episodes)
            for m in members
        }
        print(f"{label} over the seeds: " + ", ".join(f"{100 * v:.1f}" for v in table[label].values()), flush=True)
    return table


_COUNTS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight"}


def policy_description(config: dict) -> str:
    """The card's first paragraph, from the shipped policy's own training config (its mixture, what an agent observes,
    its slot assignments)."""
    f, e = config["formation"], config["env"]
    shapes = f.get("shapes") or [f["name"]]
    sizes = f"{f['min_agents']}-{f['n_agents']}" if f["name"] == "mixed" else str(f["n_agents"])
    trained_slots = e.get("train_slot_assignment") or e["slot_assignment"]
    return (
        f"One TD3 actor shared by every agent (decentralized execution), trained on a mixture of teams of {sizes} agents in "
        f"{_COUNTS.get(len(shapes), len(shapes))} shapes ({', '.join(shapes)}), each agent observing its goal, its own slot "
        f"and its {e['observed_neighbours']} nearest neighbours within {e['neighbour_radius']:g}"
        f"{' with their velocities' if e.get('observed_velocities') else ''}, in its own axes; trained on "
        f"{trained_slots} slot assignments, evaluated and deployed on {e['slot_assignment']} "
        "assignments (its config says so: no override). `policy.pt` holds the deployed actor's weights and the config it was "
        "trained with; `actor.onnx` takes the observation and the slot offset in world axes and gives the world "
        "velocity (`docs/export.md`)."
    )


def at_commits(card: dict) -> str:
    """Where the card's rows were measured: one commit, or each of several (``--only`` measures some rows again)."""
    commits = list(dict.fromkeys(row["commit"] for row in card["scenarios"]))
    if len(commits) == 1:
        return f"at commit `{commits[0]}`"
    return "at commits " + ", ".join(f"`{c}`" for c in commits) + " (each row's in card.json)"


def card_markdown(name: str, card: dict, config: dict) -> str:
    """``card.md`` of ``card`` (``card.json``), for the policy trained with ``config`` (its ``policy.pt``'s)."""
    source, training = card["source"], card["training"]
    chosen = source.get("chosen", CHOSEN_BEFORE)
    lines = [
        f"# Model card: `{name}`",
        "",
        policy_description(config),
        "",
        "## Training",
        "",
        f"- command: `{training.get('command', '?')}` at commit `{training.get('commit', '?')}`, on {training.get('cpu', '?')}",
        f"- shipped: seed `{source['member']}`'s final policy (`last.pt`: {source['frames'] / 1e6:.2f} M frames, "
        f"{source['minutes']:.0f} minutes), not a best checkpoint",
        "- each seed's training evaluation (200 episodes of the mixture): best, lowest of its last quarter, final:",
        "",
    ]
    lines += [
        f"  - {seed}: {v['best']:.3f}, {v['last_quarter_min']:.3f} ({v['hold']:.2f} of its best), {v['final']:.3f}"
        for seed, v in training["seeds"].items()
    ]
    lines += [
        "",
        "## Measured",
        "",
        f"Each row: `python evaluate.py policy={name} <overrides> episodes={card['episodes']}` (seeded episodes, strict "
        f"success: every ring and edge within d_wp at the end, no collision), {at_commits(card)} on {card['cpu']}.",
        "",
        "| scenario | group | strict success, % [95 % CI] | collisions / episode | peak memory (GiB) | seconds |",
        "|---|---|---|---:|---:|---:|",
    ]
    for row in card["scenarios"]:
        lo, hi = row["ci"]
        lines.append(
            f"| {row['label']} | {row['group']} | {100 * row['success']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] | "
            f"{row['collisions']:.3f} | {row['peak_gib']:.2f} | {row['seconds']:.0f} |"
        )
    if card.get("over_seeds"):
        members = list(next(iter(card["over_seeds"].values())))
        lines += [
            "",
            "## Over the run's seeds",
            "",
            f"The rows with a bar (>= {100 * TARGET:.0f} % strict: unseen sizes up to 50, unseen shapes, Fig. 7), "
            "each seed's final policy on the same "
            f"{card['episodes']} episodes (`python evaluate.py eval.checkpoint=<run>/<seed>/checkpoints/last.pt <overrides> "
            f"episodes={card['episodes']}`); `{source['member']}` is the shipped policy, {chosen}.",
            "",
            "| scenario | " + " | ".join(members) + " | IQM | worst |",
            "|---|" + "---:|" * (len(members) + 2),
        ]
        for label, values in card["over_seeds"].items():
            v = torch.tensor(list(values.values()))
            lines.append(
                f"| {label} | "
                + " | ".join(f"{100 * x:.1f}" for x in values.values())
                + f" | {100 * float(iqm(v)):.1f} | {100 * float(v.min()):.1f} |"
            )
    lines += ["", "Overrides of each row:", ""] + [f"- {r['label']}: `{r['overrides']}`" for r in card["scenarios"]]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name")
    parser.add_argument("--run", type=Path, required=True, help="the training run the policy came from (its seeds' logs)")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--only", nargs="*", help="labels of the scenarios to (re)evaluate; the others are kept from card.json, if there")
    parser.add_argument("--tested-episodes", type=int, default=100, help="episodes of the scenarios tests/test_policies.py replays")
    parser.add_argument(
        "--chosen",
        default=None,
        help="how the shipped seed was chosen, for the card (e.g. 'chosen on the validation suite, experiments/scale_suite.py validation'); "
        "default: what the card says already, else chosen before any evaluation",
    )
    args = parser.parse_args()
    folder = policies_root() / args.name
    previous = json.loads((folder / "card.json").read_text()) if (folder / "card.json").is_file() else {}
    kept = {r["label"]: r for r in previous.get("scenarios", [])}

    state = load_checkpoint(folder / "policy.pt")
    commit = git_commit()
    rows = []
    for group, label, overrides in SCENARIOS:
        if args.only is not None and label not in args.only:
            if label in kept:  # measured before, at its own commit (a card before per-row commits: the card's)
                rows.append({"commit": previous.get("commit"), **kept[label]})
            continue
        row = {"group": group, "label": label, "overrides": overrides, "commit": commit, **evaluate_row(args.name, overrides, args.episodes)}
        print(f"{label}: {100 * row['success']:.1f} % ({row['seconds']:.0f} s, {row['peak_gib']:.2f} GiB)", flush=True)
        rows.append(row)
    tested = {
        label: evaluate_row(args.name, overrides, args.tested_episodes)["success"]
        for _, label, overrides in SCENARIOS
        if label in TESTED and (args.only is None or label in args.only)
    }
    tested = {**{k: v for k, v in previous.get("tested_on_100", {}).items() if k not in tested}, **tested}
    origin = json.loads((args.run / "provenance.json").read_text()) if (args.run / "provenance.json").is_file() else {}
    member = Path(state["source"]["checkpoint"]).parent.parent.name
    over_seeds = over_the_seeds(args.run, member, rows, args.episodes, args.only, previous.get("over_seeds", {}))
    card = {
        "episodes": args.episodes,
        "tested_episodes": args.tested_episodes,
        "commit": commit,
        "cpu": cpu_name(),
        "scenarios": rows,
        "tested_on_100": tested,
        "source": {**state["source"], "member": member, "chosen": args.chosen or previous.get("source", {}).get("chosen", CHOSEN_BEFORE)},
        "training": {**origin, "seeds": run_summary(args.run)},
        "over_seeds": over_seeds,
    }
    holds = torch.tensor([v["hold"] for v in card["training"]["seeds"].values()])
    card["training"]["hold_iqm"], card["training"]["hold_worst"] = float(iqm(holds)), float(holds.min())
    (folder / "card.json").write_text(json.dumps(card, indent=1) + "\n")
    (folder / "card.md").write_text(card_markdown(args.name, card, state["config"]))
    print(f"-> {folder / 'card.md'}")


if __name__ == "__main__":
    main()
