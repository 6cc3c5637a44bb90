"""``report.html``: one self-contained page per evaluation, for a person to look at.

The page holds the metrics table (mean and 95 % bootstrap CI), the evaluation's figures (embedded as data URIs)
and an episode player: a canvas that plays any of the evaluated episodes (agents, their trails, the slots they
end at, the goal, obstacles; non-cooperative agents as squares), with play / pause, a step slider and an episode
picker. No server, no internet: the episodes are embedded as JSON, positions rounded to 0.01. Written by hand:
no library here turns a TorchRL rollout into a page.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import torch

from formation import reward as R
from formation.config import SlotFrame
from formation.metrics import first_episode_mask

__all__ = ["episodes_for_player", "write_report", "PLAYER_NUMBERS"]

#: at most this many coordinates are embedded (about 8 MB of JSON): a large team plays its first episodes only
PLAYER_NUMBERS = 1_500_000


def episodes_for_player(rollout, task, limit: int = PLAYER_NUMBERS) -> dict:
    """The first episode of each sub-env of ``rollout`` ``(E, T)``, as plain lists for the player: ``paths``
    ``[e][t][i] = (x, y)``, ``goal`` ``[e] = (x, y)``, ``slots`` ``[e][i]`` (where each agent's slot is at the
    last step; None for a formation given by its matrices), ``obstacles`` ``[e][m] = (x, y, r)``, ``present``,
    ``scripted`` ``[e][i]`` (bool). Only as many episodes as fit ``limit`` coordinates."""
    e_total, t_max = rollout.batch_size[:2]
    n = task.n_agents
    count = max(1, min(e_total, limit // max(1, (t_max + 1) * n * 2)))
    done = rollout["next", "done"][:count].squeeze(-1)
    lengths = [int(first_episode_mask(done[e]).sum()) for e in range(count)]
    start = rollout["agents", "position"][:count, :1]
    paths = torch.cat([start, rollout["next", "agents", "position"][:count]], dim=1).cpu()  # (E, T + 1, N, 2)
    keys = rollout.keys(True)
    first = lambda key: rollout[key][:count, 0] if key in keys else None  # noqa: E731  (per episode, its first step)
    team_index = first("team")
    team = task.episode_team(None if team_index is None else team_index.squeeze(-1), first(("agents", "slot")),
                             first(("agents", "role")))
    goal = rollout["goal"][:count, 0]
    final = torch.stack([paths[e, lengths[e]] for e in range(count)]).to(goal.device)
    slots = None
    if team.offsets is not None:
        fit = task.rewarder.slot_frame is SlotFrame.fit
        slots = R.slot_targets(final, goal, team.offsets.expand(count, n, 2), team.active.expand(count, n), fit).cpu()
    obstacles = rollout["obstacles"][:count, 0].cpu() if "obstacles" in keys else torch.zeros(count, 0, 3)
    present, scripted = team.present.expand(count, n).cpu(), team.noncooperative.expand(count, n).cpu()
    rounded = lambda t: torch.round(t * 100).div(100).tolist()  # noqa: E731
    return {
        "episodes": e_total, "playable": count, "dt": float(task.config.dt), "d_safe": float(task.d_safe),
        "paths": [rounded(paths[e, : lengths[e] + 1]) for e in range(count)],
        "goal": rounded(goal.cpu()),
        "slots": None if slots is None else rounded(slots),
        "obstacles": [[o for o in rounded(obstacles[e]) if abs(o[0]) < 1e3] for e in range(count)],
        "present": present.tolist(), "scripted": scripted.tolist(),
    }


def _data_uri(path: Path) -> str:
    kind = {"png": "image/png", "gif": "image/gif"}[path.suffix.lstrip(".")]
    return f"data:{kind};base64,{base64.b64encode(path.read_bytes()).decode()}"


def _table(summary: dict) -> str:
    rows = []
    for name, s in summary.items():
        cells = [s["mean"], s["ci_low"], s["ci_high"]]
        text = ["—" if isinstance(v, float) and math.isnan(v) else f"{v:.4g}" for v in cells]
        rows.append(f"<tr><td>{html.escape(name)}</td><td>{text[0]}</td><td>[{text[1]}, {text[2]}]</td><td>{s['n']}</td></tr>")
    return ("<table><thead><tr><th>metric</th><th>mean</th><th>95 % CI</th><th>episodes</th></tr></thead><tbody>"
            + "".join(rows) + "</tbody></table>")


def write_report(out_dir: Path, title: str, summary: dict, player: dict | None, provenance: dict) -> Path:
    """``out_dir/report.html`` from the evaluation's ``summary``, the figures already in ``out_dir`` and the
    ``player`` data of :func:`episodes_for_player` (None: no episode player, e.g. a VMAS scenario of its own)."""
    out_dir = Path(out_dir)
    figures = [p for p in (out_dir / "trajectories.png", out_dir / "errors.png", out_dir / "episode.gif") if p.is_file()]
    images = "".join(f'<figure><img alt="{p.stem}" src="{_data_uri(p)}"><figcaption>{p.name}</figcaption></figure>' for p in figures)
    facts = "".join(f"<li><b>{html.escape(str(k))}</b>: <code>{html.escape(str(v))}</code></li>" for k, v in provenance.items())
    page = (_TEMPLATE.replace("{{title}}", html.escape(title)).replace("{{table}}", _table(summary))
            .replace("{{facts}}", facts).replace("{{figures}}", images)
            .replace("{{data}}", json.dumps(player, separators=(",", ":")).replace("</", "<\\/") if player else "null"))
    path = out_dir / "report.html"
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(page)
    tmp.replace(path)  # whole or not at all
    return path


_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{{title}}</title>
<style>
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; } td, th { border-bottom: 1px solid #ddd; padding: 0.25em 0.8em; text-align: right; }
td:first-child, th:first-child { text-align: left; }
figure { display: inline-block; margin: 0.5em; } figure img { max-width: 520px; }
#player { border: 1px solid #ccc; background: #fafafa; }
.controls { margin: 0.5em 0; display: flex; gap: 0.8em; align-items: center; }
</style></head>
<body>
<h1>{{title}}</h1>
<h2>Metrics</h2>
{{table}}
<h2>Episodes</h2>
<div id="noplayer" hidden>No episode player for this evaluation.</div>
<div id="playerbox">
<div class="controls">
  <button id="play" type="button">play</button>
  <label>episode <input id="episode" type="number" min="0" value="0" style="width:5em"></label>
  <label>step <input id="step" type="range" min="0" value="0"></label>
  <span id="frame">step 0 / 0</span> <span id="playable"></span>
</div>
<canvas id="player" width="640" height="640"></canvas>
<p>Agents blue (non-cooperative: orange squares) with their trails, the slots they end at as hollow circles, the goal a red cross, obstacles black.</p>
</div>
<h2>Figures</h2>
{{figures}}
<h2>Where these numbers come from</h2>
<ul>{{facts}}</ul>
<script>
"use strict";
const DATA = {{data}};
const canvas = document.getElementById("player");
const ctx = canvas.getContext("2d");
const ui = { play: document.getElementById("play"), episode: document.getElementById("episode"),
             step: document.getElementById("step"), frame: document.getElementById("frame") };
let episode = 0, step = 0, timer = null, view = null;

function bounds(e) {
  const pts = [];
  DATA.paths[e].forEach(frame => frame.forEach((p, i) => { if (DATA.present[e][i]) pts.push(p); }));
  pts.push(DATA.goal[e]);
  if (DATA.slots) DATA.slots[e].forEach((p, i) => { if (DATA.present[e][i]) pts.push(p); });
  const xs = pts.map(p => p[0]), ys = pts.map(p => p[1]);
  const lo = [Math.min(...xs) - 1.5, Math.min(...ys) - 1.5], hi = [Math.max(...xs) + 1.5, Math.max(...ys) + 1.5];
  const scale = Math.min(canvas.width / (hi[0] - lo[0]), canvas.height / (hi[1] - lo[1]));
  const pad = [(canvas.width - (hi[0] - lo[0]) * scale) / 2, (canvas.height - (hi[1] - lo[1]) * scale) / 2];
  return { lo, hi, scale, pad };
}
function px(p) { return [view.pad[0] + (p[0] - view.lo[0]) * view.scale, canvas.height - view.pad[1] - (p[1] - view.lo[1]) * view.scale]; }

function draw() {
  const path = DATA.paths[episode], n = path[0].length;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  DATA.obstacles[episode].forEach(o => { const c = px(o); ctx.fillStyle = "#111"; ctx.beginPath();
    ctx.arc(c[0], c[1], o[2] * view.scale, 0, 2 * Math.PI); ctx.fill(); });
  if (DATA.slots) DATA.slots[episode].forEach((s, i) => { if (!DATA.present[episode][i]) return; const c = px(s);
    ctx.strokeStyle = "#7a7a7a"; ctx.lineWidth = 1; ctx.beginPath(); ctx.arc(c[0], c[1], 0.25 * view.scale, 0, 2 * Math.PI); ctx.stroke(); });
  const g = px(DATA.goal[episode]); ctx.strokeStyle = "#d62728"; ctx.lineWidth = 3; ctx.beginPath();
  ctx.moveTo(g[0] - 8, g[1] - 8); ctx.lineTo(g[0] + 8, g[1] + 8); ctx.moveTo(g[0] + 8, g[1] - 8); ctx.lineTo(g[0] - 8, g[1] + 8); ctx.stroke();
  for (let i = 0; i < n; i++) {
    if (!DATA.present[episode][i]) continue;
    const colour = DATA.scripted[episode][i] ? "#ff7f0e" : "#1f77b4";
    ctx.strokeStyle = colour; ctx.globalAlpha = 0.6; ctx.lineWidth = 1.5; ctx.beginPath();
    for (let t = 0; t <= step; t++) { const c = px(path[t][i]); if (t === 0) ctx.moveTo(c[0], c[1]); else ctx.lineTo(c[0], c[1]); }
    ctx.stroke(); ctx.globalAlpha = 1;
    const c = px(path[step][i]), r = Math.max(3, DATA.d_safe / 2 * view.scale);
    ctx.fillStyle = colour; ctx.beginPath();
    if (DATA.scripted[episode][i]) ctx.rect(c[0] - r, c[1] - r, 2 * r, 2 * r); else ctx.arc(c[0], c[1], r, 0, 2 * Math.PI);
    ctx.fill();
  }
  ui.frame.textContent = "step " + step + " / " + (path.length - 1) + " (t = " + (step * DATA.dt).toFixed(1) + " s)";
  ui.step.value = step;
}
function show(e) {
  episode = Math.max(0, Math.min(DATA.playable - 1, e | 0)); step = 0;
  ui.episode.value = episode; ui.step.max = DATA.paths[episode].length - 1; view = bounds(episode); draw();
}
function advance() {
  if (step < DATA.paths[episode].length - 1) { step += 1; draw(); } else { pause(); }
}
function pause() { if (timer !== null) { clearInterval(timer); timer = null; } ui.play.textContent = "play"; }
function play() {
  if (timer !== null) { pause(); return; }
  if (step >= DATA.paths[episode].length - 1) step = 0;
  timer = setInterval(advance, 1000 * DATA.dt); ui.play.textContent = "pause";
}
if (DATA === null) {
  document.getElementById("playerbox").hidden = true; document.getElementById("noplayer").hidden = false;
} else {
  ui.episode.max = DATA.playable - 1;
  document.getElementById("playable").textContent = "(" + DATA.playable + " of " + DATA.episodes + " episodes playable)";
  ui.play.addEventListener("click", play);
  ui.episode.addEventListener("change", () => { pause(); show(Number(ui.episode.value)); });
  ui.step.addEventListener("input", () => { pause(); step = Number(ui.step.value); draw(); });
  show(0);
}
</script>
</body></html>
"""
