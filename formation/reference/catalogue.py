"""The catalogue of choices, generated from ``conf/`` and ``policies/``: every option of every config group with one
line each, evaluate's short keys and the shipped policies with their cards.

    python -m formation.reference.catalogue > catalogue.md

The documentation site builds its page from this (``docs/_hooks/generated_pages.py``), so a new option or policy is
listed the day it lands: each line is the first sentence of the option's own header comment.
"""

from __future__ import annotations

import re
from pathlib import Path

from formation.cli.entry import EVALUATE_SHORT_KEYS
from formation.cli.store import CONF
from formation.deploy.policies import policies_root, shipped_names
from formation.reference.config import table_cell

__all__ = ["GROUPS", "option_summary", "group_defaults", "card_summary", "markdown"]

#: ``group -> what choosing it changes``, in the order a command line reads them
GROUPS = {
    "formation": "the shape and the number of agents",
    "env": "the task: observation, slots, episodes, backend",
    "reward": "the reward and when an episode succeeds",
    "algo": "the learning algorithm and its settings",
    "model": "the actor's and critics' networks",
    "logger": "where the training scalars go",
    "experiment": "presets: a whole recipe in one word",
    "hydra/launcher": "how a sweep's jobs run (`-m`)",
}
_SCHEMA_NOTE = re.compile(r"\s*Schema: [\w.]+")


def option_summary(path: Path) -> str:
    """The first sentence of the comment block that opens a YAML file of ``conf/`` (``# @package`` lines skipped)."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        text = line.lstrip("# ").strip()
        if not text.startswith("@package"):
            lines.append(text)
    text = " ".join(lines)
    match = re.search(r"^(.+?)(?<!Fig)(?<!eq)(?<!e\.g)(?<!i\.e)\.(\s|$)", text)  # not at "Fig. 4" or "eq. 5"
    return _SCHEMA_NOTE.sub("", match.group(1) if match else text).rstrip(":. ") + "."


def group_defaults() -> dict[str, str]:
    """``group -> the option python train.py composes`` with nothing on the line: Hydra's own record of the choices."""
    from hydra import compose, initialize_config_dir

    from formation.cli.store import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        choices = compose("config", return_hydra_config=True).hydra.runtime.choices
    return {group: str(option) for group, option in choices.items() if option is not None and not group.startswith("hydra/")}


def card_summary(card: Path) -> str:
    """The first paragraph of a model card after its title."""
    paragraphs = [p.strip() for p in card.read_text().split("\n\n")]
    return next((p for p in paragraphs[1:] if p and not p.startswith("#")), "")


def _group_table(group: str, default: str | None) -> list[str]:
    rows = ["| option | what it is |", "|---|---|"]
    for path in sorted((CONF / group).glob("*.yaml")):
        mark = " **(default)**" if path.stem == default else ""
        rows.append(f"| `{group}={path.stem}`{mark} | {table_cell(option_summary(path))} |")
    return rows


def markdown() -> str:
    """The whole catalogue page."""
    parts = [
        "# Catalogue",
        "",
        "Every choice a command line can make, generated from `conf/` and `policies/` when the site is built. "
        "`python train.py <group>=<option>` picks an option; each key of a group is in the "
        "[configuration reference](config.md). The default of each group is what `python train.py` runs with nothing "
        "on the line (`conf/config.yaml`); `experiment` has none.",
        "",
    ]
    defaults = group_defaults()
    for group, what in GROUPS.items():
        parts += [f"## `{group}=`: {what}", "", *_group_table(group, defaults.get(group)), ""]
    parts += [
        "## `evaluate.py`'s short keys",
        "",
        "`evaluate.py` takes these without their `eval.` prefix (`run=<run>` is `eval.run=<run>`); every other "
        "key keeps its group (`env.*`, `formation.*`, `reward.*`, `eval.*`, `device`).",
        "",
        "| short key | is | what it is |",
        "|---|---|---|",
    ]
    parts += [f"| `{key}=` | `eval.{key}` | {what} |" for key, what in EVALUATE_SHORT_KEYS.items()]
    parts += [
        "",
        "## Shipped policies",
        "",
        "Under `policies/<name>/`: the deployed actor and its config (`policy.pt`), its ONNX export and its model "
        "card. `python evaluate.py policy=<name> formation=<shape> formation.n_agents=<N>` flies one.",
        "",
        "| policy | card |",
        "|---|---|",
    ]
    for name in shipped_names(policies_root()):
        parts.append(f"| [`{name}`](../policies/{name}.md) | {table_cell(card_summary(policies_root() / name / 'card.md'))} |")
    return "\n".join(parts) + "\n"


if __name__ == "__main__":
    print(markdown())
