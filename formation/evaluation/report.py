"""``report.html``: one self-contained page per evaluation, for a person to look at.

The page holds the metrics table (mean and 95 % bootstrap CI, each metric's unit and definition), the evaluation's
figures (embedded as data URIs) and an episode player: a canvas with axes in metres that plays any evaluated episode
(agents and their trails, the formation's edges, the slots the policy aims at with their d_wp rings, the goal,
obstacles; non-cooperative agents as squares; a legend on the canvas), with play / pause, a step slider, an episode
picker and each episode's outcome (success, contacts, worst error) with a jump to the next failure. No server, no
internet: the episodes are embedded as JSON, positions rounded to 0.01; the page is ``report_page.html`` with the
data filled in. Written by hand: no library here turns a TorchRL rollout into a page.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import torch

import formation.task.reward as R
from formation.config.schema import SlotFrame
from formation.evaluation.metrics import METRIC_DEFINITIONS, first_episode_mask
from formation.evaluation.plots import drawn_edges
from formation.task.episodes import placed_obstacles

__all__ = ["episodes_for_player", "fitted_slots", "write_report", "PLAYER_NUMBERS"]

#: at most this many coordinates are embedded (about 8 MB of JSON): a large team plays its first episodes only, and
#: an episode larger than that every few steps (circle-1000's 2,001 steps: every third)
PLAYER_NUMBERS = 1_500_000


def played_steps(length: int, stride: int) -> list[int]:
    """The steps of an episode of ``length`` steps that the player shows: every ``stride``-th from 0, and the last."""
    steps = list(range(0, length + 1, stride))
    return steps if steps[-1] == length else [*steps, length]


_PAGE = Path(__file__).with_name("report_page.html")


def fitted_slots(final: torch.Tensor, goal: torch.Tensor, offsets: torch.Tensor, active: torch.Tensor) -> torch.Tensor:
    """``(E, N, 2)`` the slots a distance-only controller aims at: the formation turned about the goal, or mirrored
    and turned, whichever fits the agents' ``final`` positions ``(E, N, 2)`` best (``goal`` ``(E, 2)``, ``offsets``
    ``(E, N, 2)``, ``active`` ``(E, N)``). The classical controller keeps distances only (A_FM, A_GFM), so any
    rotation or reflection of the formation is its target; slots drawn in the world frame would show it off them."""
    turned = R.slot_targets(final, goal, offsets, active, fit_rotation=True)
    mirrored = R.slot_targets(final, goal, offsets * offsets.new_tensor([1.0, -1.0]), active, fit_rotation=True)
    residual = lambda slots: ((slots - final).square().sum(-1) * active).sum(-1)  # noqa: E731
    return torch.where((residual(mirrored) < residual(turned))[:, None, None], mirrored, turned)


def episodes_for_player(rollout, task, metrics: dict | None = None, fit_slots: bool = False, limit: int = PLAYER_NUMBERS) -> dict:
    """The first episode of each sub-env of ``rollout`` ``(E, T)``, as plain lists for the player: ``paths``
    ``[e][t][i] = (x, y)``, ``goal`` ``[e] = (x, y)``, ``slots`` ``[e][i]`` (where each agent aims at the last step:
    the policy's slot frame, or with ``fit_slots`` the best-fitting turned or mirrored formation, what a distance-only
    controller aims at; None for a formation given by its matrices), ``edges`` ``[e] = [[i, j], ...]``, ``obstacles``
    ``[e][m] = (x, y, r)``, ``present``, ``scripted`` ``[e][i]`` (bool) and, from ``metrics`` (``(E,)`` tensors),
    ``outcome`` ``[e] = {success, collisions, final_worst_error}``, ``steps`` ``[e]`` (the step of each frame of
    ``paths``). Only as many episodes as fit ``limit`` coordinates; where one does not, every few steps of it."""
    e_total, t_max = rollout.batch_size[:2]
    n = task.n_agents
    per_episode = max(1, (t_max + 1) * n * 2)
    count = max(1, min(e_total, limit // per_episode))
    stride = -(-per_episode // limit)  # ceil: 1 wherever one episode fits
    done = rollout["next", "done"][:count].squeeze(-1)
    lengths = [int(first_episode_mask(done[e]).sum()) for e in range(count)]
    frames = [played_steps(length, stride) for length in lengths]  # the steps each episode's frames show
    start = rollout["agents", "position"][:count, :1]
    paths = torch.cat([start, rollout["next", "agents", "position"][:count]], dim=1).cpu()  # (E, T + 1, N, 2)
    keys = rollout.keys(True)
    first = lambda key: rollout[key][:count, 0] if key in keys else None  # noqa: E731  (per episode, its first step)
    team_index = first("team")
    team = task.episode_team(None if team_index is None else team_index.squeeze(-1), first(("agents", "slot")), first(("agents", "role")))
    goal = rollout["goal"][:count, 0]
    final = torch.stack([paths[e, lengths[e]] for e in range(count)]).to(goal.device)
    active = team.active.expand(count, n)
    slots = None
    if team.offsets is not None:
        offsets = team.offsets.expand(count, n, 2)
        if fit_slots:
            slots = fitted_slots(final, goal, offsets, active).cpu()
        else:
            slots = R.slot_targets(final, goal, offsets, active, task.rewarder.slot_frame is SlotFrame.fit).cpu()
    edges = team.edges.expand(count, n, n).cpu()
    obstacles = rollout["obstacles"][:count, 0].cpu() if "obstacles" in keys else torch.zeros(count, 0, 3)
    present, scripted = team.present.expand(count, n).cpu(), team.noncooperative.expand(count, n).cpu()
    rounded = lambda t: torch.round(t * 100).div(100).tolist()  # noqa: E731
    outcome = None
    if metrics is not None:
        outcome = [
            {
                "success": bool(metrics["success"][e] > 0.5),
                "collisions": int(metrics["collisions"][e]),
                "final_worst_error": round(float(metrics["final_worst_error"][e]), 3),
            }
            for e in range(count)
        ]
    return {
        "episodes": e_total,
        "playable": count,
        "dt": float(task.config.dt),
        "d_safe": float(task.d_safe),
        "d_wp": float(task.config.d_wp),
        "paths": [rounded(paths[e, frames[e]]) for e in range(count)],
        "steps": frames,
        "stride": stride,
        "goal": rounded(goal.cpu()),
        "slots": None if slots is None else rounded(slots),
        "edges": [drawn_edges(final[e].cpu(), edges[e], active[e].cpu()).tolist() for e in range(count)],
        "obstacles": [rounded(obstacles[e][placed_obstacles(obstacles[e])]) for e in range(count)],
        "present": present.tolist(),
        "scripted": scripted.tolist(),
        "outcome": outcome,
    }


def _data_uri(path: Path) -> str:
    kind = {"png": "image/png", "gif": "image/gif"}[path.suffix.lstrip(".")]
    return f"data:{kind};base64,{base64.b64encode(path.read_bytes()).decode()}"


def _table(summary: dict) -> str:
    rows = []
    for name, s in summary.items():
        cells = [s["mean"], s["ci_low"], s["ci_high"]]
        text = ["—" if isinstance(v, float) and math.isnan(v) else f"{v:.4g}" for v in cells]
        unit, meaning = METRIC_DEFINITIONS.get(name, ("", ""))
        rows.append(
            f"<tr><td>{html.escape(name)}</td><td>{text[0]}</td><td>[{text[1]}, {text[2]}]</td><td>{s['n']}</td>"
            f"<td>{html.escape(unit)}</td><td class='what'>{html.escape(meaning)}</td></tr>"
        )
    return (
        "<table><thead><tr><th>metric</th><th>mean</th><th>95 % CI</th><th>episodes</th><th>unit</th><th class='what'>what it is</th>"
        "</tr></thead><tbody>" + "".join(rows) + "</tbody></table>"
    )


def write_report(out_dir: Path, title: str, summary: dict, player: dict | None, provenance: dict) -> Path:
    """``out_dir/report.html`` from the evaluation's ``summary``, the figures already in ``out_dir`` and the
    ``player`` data of :func:`episodes_for_player` (None: no episode player, e.g. a VMAS scenario of its own)."""
    out_dir = Path(out_dir)
    figures = [p for p in (out_dir / "trajectories.png", out_dir / "errors.png", out_dir / "episode.gif") if p.is_file()]
    images = "".join(f'<figure><img alt="{p.stem}" src="{_data_uri(p)}"><figcaption>{p.name}</figcaption></figure>' for p in figures)
    facts = "".join(f"<li><b>{html.escape(str(k))}</b>: <code>{html.escape(str(v))}</code></li>" for k, v in provenance.items())
    page = (
        _PAGE.read_text()
        .replace("{{title}}", html.escape(title))
        .replace("{{table}}", _table(summary))
        .replace("{{facts}}", facts)
        .replace("{{figures}}", images)
        .replace("{{data}}", json.dumps(player, separators=(",", ":")).replace("</", "<\\/") if player else "null")
    )
    path = out_dir / "report.html"
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(page)
    tmp.replace(path)  # whole or not at all
    return path
