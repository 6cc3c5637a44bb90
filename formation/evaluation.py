"""Evaluation metrics: pure functions over a rollout TensorDict, plus seeded batched episodes.

A rollout from :func:`run_episodes` has batch shape ``(E, T)``: E episodes side by side, T =
``max_steps`` steps, so every sub-env's *first* episode is complete inside it; later steps
(after an episode ended and the env auto-reset) are masked out by :func:`first_episode_mask`.

Per-episode metrics (each ``(E,)``):

* ``success``: at the episode's last step every cooperative agent is within d_wp of its goal
  distance and every formation edge between cooperative agents within d_wp of its length, and
  no two agents came closer than d_safe during the episode;
* ``goal_reached``: the paper's terminal condition alone (rings) at the last step;
* ``time_to_goal``: steps until the formation condition first held (NaN if never);
* ``final_formation_error`` / ``mean_formation_error``: mean | |p_i - p_j| - A_FM_ij | over
  cooperative edges, at the last step / averaged over the episode's steps;
* ``min_distance``: smallest inter-agent distance over the episode;
* ``collisions``: contacts, i.e. pairs closer than d_safe, each counted once per contact;
* ``path_ratio``: path length over the straight start-to-end distance, mean over cooperative agents;
* ``episode_return``: sum over steps of the mean per-agent reward.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.envs.utils import ExplorationType, set_exploration_type

from formation.reward import pairwise_distances

__all__ = ["first_episode_mask", "episode_metrics", "summarize", "run_episodes", "METRICS"]

METRICS = (
    "success",
    "goal_reached",
    "time_to_goal",
    "final_formation_error",
    "mean_formation_error",
    "min_distance",
    "collisions",
    "path_ratio",
    "episode_return",
)


def first_episode_mask(done: Tensor) -> Tensor:
    """``(E, T)`` done flags -> ``(E, T)`` bool, True on the steps of each env's first episode (its done included)."""
    done = done.long()
    return (done.cumsum(-1) - done) == 0


def _take_last(x: Tensor, last: Tensor) -> Tensor:
    """``x`` ``(E, T, ...)``, ``last`` ``(E,)`` step indices -> ``(E, ...)``."""
    index = last.view(-1, *([1] * (x.ndim - 1))).expand(-1, 1, *x.shape[2:])
    return x.gather(1, index).squeeze(1)


def episode_metrics(rollout: TensorDictBase, a_fm: Tensor, active: Tensor, d_safe: float = 1.0, edge_mask: Tensor | None = None) -> dict[str, Tensor]:
    """Per-episode metrics ``(E,)`` of the first episode of every sub-env; see the module docstring.

    ``rollout``: batch ``(E, T)`` with ``("agents", "position")``, ``("next", "agents", "position")``,
    ``("next", "agents", "reward")``, ``("next", "done")``, ``("next", "rings_reached")`` and
    ``("next", "formation_reached")``. ``a_fm`` ``(N, N)``; ``active`` ``(N,)`` bool (cooperative agents).
    """
    done = rollout["next", "done"].squeeze(-1)
    mask = first_episode_mask(done)  # (E, T)
    last = mask.sum(-1) - 1  # (E,) index of the episode's last step
    steps = mask.float()

    positions = rollout["next", "agents", "position"]  # (E, T, N, 2)
    start = rollout["agents", "position"][:, 0]  # (E, N, 2)
    n = positions.shape[-2]
    eye = torch.eye(n, dtype=torch.bool, device=positions.device)
    edges = (~eye if edge_mask is None else edge_mask & ~eye) & active.unsqueeze(-1) & active.unsqueeze(-2)
    pair = pairwise_distances(positions)  # (E, T, N, N)
    edge_error = ((pair - a_fm).abs() * edges).sum((-1, -2)) / edges.sum().clamp_min(1)  # (E, T)

    reached = rollout["next", "formation_reached"].squeeze(-1) & mask
    first_reach = torch.where(reached.any(-1), reached.float().argmax(-1).float() + 1, torch.full_like(last, math.nan, dtype=torch.float))

    upper = torch.triu(torch.ones(n, n, dtype=torch.bool, device=pair.device), diagonal=1)
    close = (pair < d_safe) & upper  # (E, T, N, N)
    close_before = torch.cat([((pairwise_distances(start) < d_safe) & upper).unsqueeze(1), close[:, :-1]], dim=1)
    contacts = ((close & ~close_before).flatten(-2).sum(-1) * mask).sum(-1)  # (E,)
    collided = (close.flatten(-2).any(-1) & mask).any(-1)

    off_diag = pair.masked_fill(eye, math.inf).flatten(-2).min(-1).values  # (E, T)
    min_distance = off_diag.masked_fill(~mask, math.inf).min(-1).values

    path = torch.cat([start.unsqueeze(1), positions], dim=1)
    step_len = torch.linalg.vector_norm(path[:, 1:] - path[:, :-1], dim=-1) * steps.unsqueeze(-1)  # (E, T, N)
    straight = torch.linalg.vector_norm(_take_last(positions, last) - start, dim=-1)  # (E, N)
    ratio = step_len.sum(1) / straight.clamp_min(1e-3)
    path_ratio = (ratio * active).sum(-1) / active.sum()

    reward = rollout["next", "agents", "reward"].squeeze(-1).mean(-1)  # (E, T)
    final_formation = _take_last(rollout["next", "formation_reached"].squeeze(-1), last)
    return {
        "success": (final_formation & ~collided).float(),
        "goal_reached": _take_last(rollout["next", "rings_reached"].squeeze(-1), last).float(),
        "time_to_goal": first_reach,
        "final_formation_error": _take_last(edge_error, last),
        "mean_formation_error": (edge_error * steps).sum(-1) / steps.sum(-1),
        "min_distance": min_distance,
        "collisions": contacts.float(),
        "path_ratio": path_ratio,
        "episode_return": (reward * steps).sum(-1),
    }


def summarize(metrics: dict[str, Tensor], n_boot: int = 1000, seed: int = 0) -> dict[str, dict[str, float]]:
    """Mean and 95 % bootstrap CI over episodes of each metric (NaNs, e.g. never reached, ignored)."""
    gen = torch.Generator().manual_seed(seed)
    out = {}
    for name, values in metrics.items():
        v = values.detach().double().cpu()
        v = v[~v.isnan()]
        if v.numel() == 0:
            out[name] = {"mean": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": 0}
            continue
        idx = torch.randint(v.numel(), (n_boot, v.numel()), generator=gen)
        boot = v[idx].mean(-1)
        out[name] = {
            "mean": float(v.mean()),
            "ci_low": float(boot.quantile(0.025)),
            "ci_high": float(boot.quantile(0.975)),
            "n": int(v.numel()),
        }
    return out


@torch.no_grad()
def run_episodes(env, policy=None, seed: int | None = None) -> TensorDictBase:
    """One full episode per sub-env of ``env`` with the deterministic ``policy`` (None: uniform random).

    Returns the ``(E, max_steps)`` rollout; reseeding with ``seed`` replays the same scenarios.
    """
    if seed is not None:
        env.set_seed(seed)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        return env.rollout(env.config.max_steps, policy, break_when_any_done=False, auto_reset=True)


# ------------------------------------------------------------------------------------ the CLI's work

_SCENARIO_PREFIXES = ("env.", "formation.", "reward.")


def _markdown(rows: list[tuple[str, dict[str, dict[str, float]]]], names=METRICS) -> str:
    header = "| policy | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names) + "\n"
    lines = []
    for label, summary in rows:
        cells = [f"{summary[n]['mean']:.3g} [{summary[n]['ci_low']:.3g}, {summary[n]['ci_high']:.3g}]" for n in names]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return header + "\n".join(lines) + "\n"


def evaluate_policy(config, policy_kind: str, actor_state=None, out_dir=None, label: str = ""):
    """Run ``config.eval.episodes`` seeded episodes of one policy; write metrics.json, summary.md, PNG, GIF."""
    import json
    from pathlib import Path

    from omegaconf import OmegaConf

    from formation.baselines import ClassicalGains, make_classical_policy
    from formation.env import make_env
    from formation.models import make_actor
    from formation.plots import animate_episode, plot_trajectories

    ev = config.eval
    env = make_env(config, num_envs=ev.episodes, seed=ev.seed)
    if policy_kind == "rl":
        policy = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model, env.device)
        policy.load_state_dict(actor_state)
    elif policy_kind == "classical":
        policy = make_classical_policy(env.formation, env.config.v_max, ClassicalGains(ev.k_f, ev.k_g, ev.k_r, ev.r_rep))
    elif policy_kind == "random":
        policy = None
    else:
        raise ValueError(f"eval.policy = {policy_kind!r}; known: rl, classical, random")
    rollout = run_episodes(env, policy, seed=ev.seed)
    metrics = episode_metrics(rollout, env.formation.a_fm, env.active_agents, env.reward_config.d_safe, env.formation_edges)
    summary = summarize(metrics)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenario = OmegaConf.to_container(OmegaConf.structured(config), resolve=True, enum_to_str=True)
    (out / "metrics.json").write_text(json.dumps({"policy": policy_kind, "summary": summary, "config": scenario}, indent=2))
    table = _markdown([(label or policy_kind, summary)])
    (out / "summary.md").write_text(table)
    noncoop = list(config.env.noncooperative)
    plot_trajectories(rollout, env.formation, out / "trajectories.png", noncooperative=noncoop,
                      d_safe=env.reward_config.d_safe, title=f"{label or policy_kind}: {env.formation.name}-{env.n_agents}")
    if ev.gif:
        animate_episode(rollout, env.formation, out / "episode.gif", noncooperative=noncoop, d_safe=env.reward_config.d_safe)
    return out, table, summary


def evaluate_from_config(cfg):
    """Everything ``evaluate.py`` does: yields ``(out_dir, markdown table)`` per evaluation."""
    from pathlib import Path

    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from formation.checkpoint import CheckpointError, config_mismatches, find_checkpoint, load_checkpoint, run_dir_of
    from formation.cli import validate
    from formation.config import Config, ConfigError, as_config
    from formation.trainer import ARCHITECTURE_KEYS

    try:
        task = list(HydraConfig.get().overrides.task)
    except ValueError:  # called outside a Hydra app
        task = []
    scenario = [o for o in task if o.startswith(_SCENARIO_PREFIXES)]
    groups = [o.split("=", 1)[0] for o in task if o.startswith(("formation=", "env=", "reward="))]
    ev = cfg.eval

    def with_eval(config_dict):
        merged = OmegaConf.merge(OmegaConf.structured(Config), config_dict)
        for group in groups:  # a whole group chosen on the command line replaces the run's
            merged[group] = cfg[group]
        merged = OmegaConf.merge(merged, OmegaConf.from_dotlist(scenario))
        merged.eval = ev
        if ev.noncooperative is not None:
            merged.env.noncooperative = list(ev.noncooperative)
        return as_config(merged)

    try:
        if ev.policy != "rl" and not (ev.run or ev.checkpoint):
            config = with_eval(OmegaConf.to_container(cfg, resolve=True))
            validate(config)
            out, table, _ = evaluate_policy(config, ev.policy, out_dir=Path(HydraConfig.get().runtime.output_dir) / (ev.name or ev.policy))
            yield out, table
            return
        if not (ev.run or ev.checkpoint):
            raise ConfigError("eval.policy = rl needs eval.run=<run dir> or eval.checkpoint=<file>")
        if ev.checkpoint:
            checkpoints = [find_checkpoint(ev.checkpoint)]
        else:
            root = Path(ev.run)
            try:
                checkpoints = [find_checkpoint(root)]
            except CheckpointError:
                checkpoints = sorted(find_checkpoint(d) for d in root.iterdir() if (d / "checkpoints").is_dir())
                if not checkpoints:
                    raise
        rows = []
        for path in checkpoints:
            state = load_checkpoint(path)
            config = with_eval(state["config"])
            current = OmegaConf.to_container(OmegaConf.structured(config), resolve=True, enum_to_str=True)
            diffs = config_mismatches(state["config"], current, ARCHITECTURE_KEYS)
            if diffs:
                raise CheckpointError(f"checkpoint {path} does not fit the requested scenario:\n  " + "\n  ".join(diffs))
            validate(config)
            run_dir = run_dir_of(path)
            label = f"{ev.policy} {run_dir.name}"
            out, table, summary = evaluate_policy(config, ev.policy, state["actor"], run_dir / "eval" / (ev.name or ev.policy), label=label)
            rows.append((label, summary))
            yield out, table
        if len(rows) > 1:
            comparison = Path(ev.run) / "eval" / (ev.name or ev.policy)
            comparison.mkdir(parents=True, exist_ok=True)
            table = _markdown(rows)
            (comparison / "comparison.md").write_text(table)
            yield comparison, table
    except (ConfigError, CheckpointError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
