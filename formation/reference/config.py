"""The configuration reference, generated from the typed schema: every key, its type, default and comment.

    python -m formation.reference.config > reference.md

The documentation site builds its page from this (``docs/_hooks/config_reference.py``), so the reference
cannot drift from the code: each comment is the one written beside the field in its dataclass, each default
the schema's (which ``tests/test_config.py`` holds equal to the YAML's).
"""

from __future__ import annotations

import dataclasses
import inspect
import io
import re
import textwrap
import tokenize
import typing
from enum import Enum
from pathlib import Path
from typing import Any

from formation.algorithms import ALGORITHMS
from formation.cli.store import CONF
from formation.config.paper import PAPER
from formation.config.schema import Config

__all__ = ["field_comments", "yaml_comments", "schema_rows", "reference_sections", "table_cell", "markdown"]

# the file of each group whose comments stand in for a field that has none in its dataclass (each sets every key)
_BASE_FILES = {
    "formation": "formation/v.yaml",
    "env": "env/default.yaml",
    "reward": "reward/hold_slot.yaml",
    "model": "model/mlp.yaml",
    "logger": "logger/csv.yaml",
    "algo": "algo/td3_fast.yaml",
    "": "config.yaml",
    "eval": "evaluate.yaml",
}


def field_comments(cls: type, above: bool = True) -> dict[str, str]:
    """``field or member name -> the comment written on its line`` in ``cls``'s source (a dataclass or an Enum);
    ``above``: for a field without one, the comment lines just before it."""
    source = textwrap.dedent(inspect.getsource(cls))
    comments, line_names, before = {}, {}, []  # before: the comment lines just before a field
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.NAME and token.start[1] == 4 and token.start[0] not in line_names:
            line_names[token.start[0]] = token.string
            if before and above:
                comments[token.string] = " ".join(before)
            before = []
        elif token.type == tokenize.COMMENT:
            text = token.string.lstrip("# ").strip()
            if token.start[0] in line_names:
                comments[line_names[token.start[0]]] = text
            elif token.start[1] == 4:
                before.append(text)
    return comments


def yaml_comments(path: Path, prefix: str = "") -> dict[str, str]:
    """``dotted key -> its line's comment`` in a YAML file of ``conf/`` (nested keys by their indentation)."""
    comments, stack = {}, []  # stack: (indent, key) of the mappings the line is in
    for line in path.read_text().splitlines():
        match = re.match(r"^(\s*)([A-Za-z_]\w*):(.*)$", line)
        if not match:
            continue
        indent, key, rest = len(match.group(1)), match.group(2), match.group(3)
        while stack and stack[-1][0] >= indent:
            stack.pop()
        dotted = prefix + ".".join([*(k for _, k in stack), key])
        if "#" in rest:
            comments[dotted] = rest.split("#", 1)[1].strip()
        stack.append((indent, key))
    return comments


def _yaml_fallback() -> dict[str, str]:
    out = {}
    for group, file in _BASE_FILES.items():
        out.update(yaml_comments(CONF / file, f"{group}." if group and file.startswith(f"{group}/") else ""))
    for name in ("mappo",):  # the other algorithm schema's base file
        out.update({f"algo[{name}].{k.removeprefix('algo.')}": v for k, v in yaml_comments(CONF / f"algo/{name}.yaml", "algo.").items()})
    return out


def _type_name(tp) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Union:
        inner = [a for a in args if a is not type(None)]
        return f"{_type_name(inner[0])} or null" if len(inner) == 1 else " | ".join(_type_name(a) for a in inner)
    if origin in (list, typing.List):
        return f"list of {_type_name(args[0])}" if args else "list"
    if origin in (dict, typing.Dict):
        return "mapping"
    if isinstance(tp, type) and issubclass(tp, Enum):
        return " \\| ".join(m.value for m in tp)
    return getattr(tp, "__name__", str(tp))


def _default(field: dataclasses.Field):
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return field.default


def _shown(value) -> str:
    if isinstance(value, Enum):
        value = value.value
    if value is None:
        return "`null`"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    return f"`{value}`"


def schema_rows(cls: type, prefix: str = "", fallback: dict[str, str] | None = None) -> list[tuple[str, str, str, str]]:
    """``(dotted key, type, default, comment)`` of every leaf field of the dataclass ``cls``, nested ones expanded;
    a field without a comment of its own takes ``fallback[dotted key]`` (its YAML line's)."""
    hints = typing.get_type_hints(cls)
    comments, inline = field_comments(cls), field_comments(cls, above=False)
    fallback = fallback or {}
    rows = []
    for field in dataclasses.fields(cls):
        default, tp = _default(field), hints[field.name]
        key = f"{prefix}{field.name}"
        if dataclasses.is_dataclass(default):
            rows.extend(schema_rows(type(default), key + ".", fallback))
            continue
        comment = inline.get(field.name) or fallback.get(key) or comments.get(field.name, "")  # its line's, its YAML's, above it
        if isinstance(tp, type) and issubclass(tp, Enum):
            choices = field_comments(tp)
            comment += "".join(f"<br>`{m.value}`: {choices[m.name]}" for m in tp if m.name in choices)
        rows.append((key, _type_name(tp), _shown(default), comment))
    return rows


def paper_values() -> dict[str, Any]:
    """``dotted key -> the paper's value`` where it is not the default (``formation.config.paper.PAPER``; ``algo``: TD3's)."""
    return {f"{group}.{key}": value for group, values in PAPER.items() for key, value in values.items()}


def table_cell(text: str) -> str:
    """``text`` safe in a Markdown table cell: outside code spans a ``|`` escaped (else it ends the cell) and ``<``,
    ``>`` as entities (else the browser swallows ``seed_<k>/`` as a tag); the ``<br>`` joining enum choices stays."""
    parts = text.split("`")
    for i in range(0, len(parts), 2):  # the even parts lie outside code spans
        lines = parts[i].split("<br>")
        parts[i] = "<br>".join(line.replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;") for line in lines)
    return "`".join(parts)


def _table(rows, paper: dict[str, Any] | None = None) -> str:
    lines = ["| key | type | default | what it is |", "|---|---|---|---|"]
    for k, t, d, c in rows:
        if paper is not None and k in paper:
            d = f"{d} (paper: {_shown(paper[k])})"
        lines.append(f"| `{k}` | {t} | {d} | {table_cell(c)} |")
    return "\n".join(lines)


def reference_sections() -> list[tuple[str, list[tuple[str, str, str, str]], bool]]:
    """``(heading, rows, show the paper's values)`` of every table of the page: one per group of the root
    schema, the top-level keys, one per algorithm's schema; each row ``(dotted key, type, default, comment)``."""
    hints = typing.get_type_hints(Config)
    comments, fallback = field_comments(Config), _yaml_fallback()
    sections, top = [], []
    for field in dataclasses.fields(Config):
        default = _default(field)
        if field.name == "algo":
            continue
        if dataclasses.is_dataclass(default):
            sections.append((f"`{field.name}`", schema_rows(type(default), field.name + ".", fallback), True))
        else:
            top.append((field.name, _type_name(hints[field.name]), _shown(default), comments.get(field.name) or fallback.get(field.name, "")))
    sections.append(("Top level", top, True))
    schemas: dict[type, list[str]] = {}
    for name, cls in ALGORITHMS.items():
        schemas.setdefault(cls.config_class, []).append(name)
    for schema, names in schemas.items():
        own = {f"algo.{k.split('.', 1)[1]}": v for k, v in fallback.items() if k.startswith(f"algo[{names[0]}].")}
        sections.append(
            (
                f"`algo` ({', '.join(f'`algo={n}`' for n in names)}: `{schema.__name__}`)",
                schema_rows(schema, "algo.", {**fallback, **own}),
                "td3" in names,
            )
        )
    return sections


def markdown() -> str:
    """The whole reference page: one table per group of the root schema, one per algorithm's schema."""
    parts = [
        "# Configuration reference",
        "",
        "Generated from the typed schema (`formation/config/schema.py`, each algorithm's beside its class) when the site "
        "is built: every key, its type, its default and the comment written beside it. A group's YAML in `conf/` "
        "sets the same keys (`python train.py --cfg job` prints the composed config of a command line). The defaults are "
        "what `python train.py` with nothing on the line runs: the recipe that learns any team (`env/default.yaml`, "
        "`reward/hold_slot.yaml`, `algo/td3_fast.yaml`). The paper's task, reward and Table 1 are a named override, "
        "`env=paper reward=paper algo=td3`; where the paper's value is another, the default column gives it.",
        "",
    ]
    paper = paper_values()
    for heading, rows, compare in reference_sections():
        parts += [f"## {heading}", "", _table(rows, paper if compare else None), ""]
    return "\n".join(parts)


if __name__ == "__main__":
    print(markdown())
