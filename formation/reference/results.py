"""The results page and the README's results table, generated from run folders: no number is copied by hand.
The site's build imports it (``docs/_hooks/generated_pages.py``); ``experiments/results.py`` is its command line.

    # 1. keep what a set of runs measured (each seed's final evaluation, its classical baseline, where it came from)
    .venv/bin/python experiments/results.py collect "V-3 (make train)=outputs/v3_make_train" --page training.md
    # 2. write docs' results page is built from results/ by the site; the README's table is rewritten here
    .venv/bin/python experiments/results.py render --readme README.md

``collect LABEL=DIR`` reads every run of DIR (a sweep folder of runs, a ``run.seeds`` run's ``seed_<k>/``, or one
run): its final evaluation ``eval/<--rl>/metrics.json`` (``python evaluate.py run=DIR``: ``last.pt``, the policy the
run ended with), the classical controller's on the same scenarios (``eval/<--classical>/metrics.json``, if there), the
frames and minutes of ``last.pt`` and the run's ``provenance.json`` (commit, command, CPU; written by ``train.py``).
It writes ``results/<label>/<run>.json``, small files that are committed, so that a fresh clone renders the same page.
``render`` turns ``results/`` into the README's table (between ``<!-- results:begin -->`` and ``<!-- results:end -->``)
and the site's ``results.md`` (``docs/_hooks/generated_pages.py`` calls :func:`results_page`).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import torch

from formation.evaluation.metrics import iqm_ci
from formation.runs.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[2]

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def runs_of(folder: Path) -> list[Path]:
    """The runs in ``folder``: its ``seed_<k>/`` members, the runs of a sweep, or the folder itself."""
    members = sorted(folder.glob("seed_*/checkpoints"), key=lambda p: int(p.parent.name.removeprefix("seed_")))
    if members:
        return [m.parent for m in members]
    sweep = sorted((d for d in folder.iterdir() if (d / "checkpoints").is_dir()), key=lambda d: (len(d.name), d.name))
    return sweep or [folder]


def _summary(path: Path) -> dict | None:
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    return {"summary": data["summary"], "provenance": data.get("provenance", {}), "episodes": data["config"]["eval"]["episodes"]}


def collect(label: str, folder: Path, out: Path, rl: str, classical: str, page: str, commit: str | None = None, cpu: str | None = None) -> list[Path]:
    """``results/<label>/<run>.json`` for every run of ``folder``; see the module docstring. A label collected
    before keeps its place in the table; a new one comes last."""
    written = []
    known = {r["label"]: r["order"] for records in load_results(out).values() for r in records}
    order = known.get(label, max(known.values(), default=-1) + 1)
    for run in runs_of(folder):
        evaluation = _summary(run / "eval" / rl / "metrics.json")
        if evaluation is None:
            raise SystemExit(f"error: {run / 'eval' / rl / 'metrics.json'} is missing: run `python evaluate.py run={run} eval.name={rl}` first")
        state = load_checkpoint(run / "checkpoints" / "last.pt")
        written = [f for f in (run / "provenance.json", run.parent / "provenance.json") if f.is_file()]  # a run.seeds member: its run's
        origin = json.loads(written[0].read_text()) if written else {}
        origin.update({k: v for k, v in (("commit", commit), ("cpu", cpu)) if v})  # runs older than provenance.json
        if "command" not in origin and (run / ".hydra" / "overrides.yaml").is_file():
            overrides = [line[2:].strip() for line in (run / ".hydra" / "overrides.yaml").read_text().splitlines() if line.startswith("- ")]
            origin["command"] = "python train.py " + " ".join(overrides)
        config = state["config"]
        record = {
            "label": label,
            "order": order,
            "run": run.name,
            "page": page,
            "seed": config["seed"],
            "team": f"{config['formation']['name']}-{config['formation']['n_agents']}",
            "frames": state["counters"]["frames"],
            "minutes": state["counters"]["minutes"],
            "training": origin,
            "rl": evaluation,
            "classical": _summary(run / "eval" / classical / "metrics.json"),
        }
        path = out / re.sub(r"[^A-Za-z0-9_.-]+", "_", label).strip("_") / f"{run.name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(record, indent=1) + "\n")
        written.append(path)
    return written


def load_results(root: Path) -> dict[str, list[dict]]:
    """``label -> its runs' records``, labels in the order they were first collected."""
    groups: dict[str, list[dict]] = {}
    records = [json.loads(path.read_text()) for path in sorted(root.glob("*/*.json"))]
    for record in sorted(records, key=lambda r: r["order"]):  # stable: the runs of a label in their folders' order
        groups.setdefault(record["label"], []).append(record)
    return groups


def _percent(values: torch.Tensor) -> str:
    mid, low, high = iqm_ci(values)
    return f"{100 * mid:.1f} [{100 * low:.1f}, {100 * high:.1f}]"


def _commit(commit: str, links_from: str) -> str:
    """The README's full 12-digit commit; the site's first 7 digits (and ``+dirty``), as ``git log --oneline`` shows it."""
    return commit if links_from == "README" else commit[:7] + ("+dirty" if commit.endswith("+dirty") else "")


def table(groups: dict[str, list[dict]], links_from: str = "README") -> str:
    """The Markdown results table: one row per label. ``links_from`` README or docs: where its page links point."""
    header = (
        (
            "| preset (page) | team | seeds | final strict success, % IQM [95 % CI] | range over seeds, % | classical, % "
            "| frames per seed (M) | minutes per seed | CPU | commit |"
        )
        if links_from == "README"
        # the site's: fits 1,280 px
        else (
            "| preset (page) | team | seeds | success, % IQM [95 % CI] | range, % | classical, % | M frames a seed | minutes a seed | CPU | commit |"
        )
    )
    rows = [header, "|---|---|---:|---|---|---:|---:|---:|---|---|"]
    for label, records in groups.items():
        success = torch.tensor([r["rl"]["summary"]["success"]["mean"] for r in records], dtype=torch.float64)
        classical = [r["classical"]["summary"]["success"]["mean"] for r in records if r["classical"]]
        page = records[0]["page"]
        link = f"[{label}]({'docs/' if links_from == 'README' else ''}{page})" if page else label
        origin = records[0]["training"]
        rows.append(
            f"| {link} | {records[0]['team']} | {len(records)} | {_percent(success)} | {100 * success.min():.1f}-{100 * success.max():.1f} "
            f"| {'—' if not classical else f'{100 * sum(classical) / len(classical):.1f}'} "
            f"| {sum(r['frames'] for r in records) / len(records) / 1e6:.2f} | {sum(r['minutes'] for r in records) / len(records):.1f} "
            f"| {origin.get('cpu', '?')} | `{_commit(origin.get('commit', '?'), links_from)}` |"
        )
    return "\n".join(rows)


def results_page(groups: dict[str, list[dict]], links_from: str = "docs") -> str:
    """The site's results page: the table, then each row's seeds, episodes and commands."""
    parts = [
        "# Results",
        "",
        "Generated from `results/` by `experiments/results.py` (each file there was collected from a run folder: "
        "its final policy's evaluation, `last.pt` on seeded episodes, and where the run came from). Strict success: "
        "at the time limit every ring and formation edge within d_wp, and no collision during the episode.",
        "",
    ]
    if not groups:
        return "\n".join(parts + ["No results collected yet: see `experiments/results.py`."])
    parts += [table(groups, links_from), ""]
    for label, records in groups.items():
        origin, evaluation = records[0]["training"], records[0]["rl"]
        parts += [
            f"## {label}",
            "",
            f"- seeds {', '.join(str(r['seed']) for r in records)}: final success "
            + ", ".join(f"{100 * r['rl']['summary']['success']['mean']:.1f} %" for r in records),
            f"- each on {evaluation['episodes']} seeded episodes (`{evaluation['provenance'].get('command', 'python evaluate.py')}`)",
            f"- trained by `{origin.get('command', '?')}` at `{origin.get('commit', '?')}` on {origin.get('cpu', '?')}",
            "",
        ]
    return "\n".join(parts)


def render_readme(readme: Path, groups: dict[str, list[dict]]) -> None:
    """Rewrite the README's table between the markers."""
    text = readme.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"error: {readme} has no {BEGIN} ... {END} block for the table")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(f"{head}{BEGIN}\n{table(groups, 'README')}\n{END}{tail}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    take = sub.add_parser("collect", help="keep what run folders measured under results/")
    take.add_argument("groups", nargs="+", help="LABEL=DIR")
    take.add_argument("--rl", default="rl", help="the evaluation name of the final policy (eval.name)")
    take.add_argument("--classical", default="classical", help="the evaluation name of the classical controller")
    take.add_argument("--page", default="", help="the docs page the row links to, e.g. training.md")
    take.add_argument("--commit", help="the commit the runs trained at, where they predate provenance.json")
    take.add_argument("--cpu", help="the CPU they trained on, likewise")
    show = sub.add_parser("render", help="the README's table from results/")
    show.add_argument("--readme", type=Path, default=ROOT / "README.md")
    for p in (take, show):
        p.add_argument("--results", type=Path, default=ROOT / "results")
    args = parser.parse_args(argv)
    if args.command == "collect":
        for group in args.groups:
            label, _, folder = group.rpartition("=")  # the last "=": a label may hold one (experiment=generalist)
            if not label or not Path(folder).is_dir():
                raise SystemExit(f"error: {group!r}: need LABEL=DIR with an existing DIR")
            for path in collect(label, Path(folder), args.results, args.rl, args.classical, args.page, args.commit, args.cpu):
                print(f"-> {path}")
    else:
        groups = load_results(args.results)
        render_readme(args.readme, groups)
        print(table(groups))


if __name__ == "__main__":
    main()
