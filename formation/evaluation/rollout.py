"""Episodes played and read: a policy's seeded batched episodes, what an evaluation of them costs in memory, and
what a collected training batch says.

``run_episodes`` plays one full episode per sub-env with a deterministic policy and keeps only what the metrics, the
pictures and the player read (``ROLLOUT_KEYS``); ``check_fits`` refuses, in one line, an evaluation that would not
fit this machine's free memory. The trainer and the paired test use these alone, without the evaluation's pictures,
report or command line (``formation.evaluation.evaluate``).
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from formation.config.schema import Config, ConfigError
from formation.evaluation.metrics import METRIC_CHUNK_ELEMENTS

__all__ = ["ROLLOUT_KEYS", "run_episodes", "rollout_bytes", "available_bytes", "check_fits", "episode_stats", "mean_over_seeds"]


#: what the metrics, the pictures and the player read of a rollout: the observations and actions, most of
#: its memory (a 100-agent team's observations are 20x its positions), are dropped step by step
ROLLOUT_KEYS = (
    ("agents", "position"),
    ("next", "agents", "position"),
    ("next", "agents", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "rings_reached"),
    ("next", "formation_reached"),
    "goal",
    "team",
    "obstacles",
    ("agents", "slot"),
    ("next", "agents", "slot"),
    ("agents", "role"),
)


@torch.no_grad()
def run_episodes(env, policy=None, seed: int | None = None, keys: tuple | None = ROLLOUT_KEYS) -> TensorDictBase:
    """One full episode per sub-env of ``env`` with the deterministic ``policy`` (None: uniform random).

    Returns the ``(E, max_steps)`` rollout of ``keys`` (None: every key, as ``env.rollout`` returns it);
    reseeding with ``seed`` replays the same scenarios. The steps are those of ``env.rollout(max_steps,
    policy, break_when_any_done=False)``; only the kept keys are stored as the episodes run, so the memory
    is that of the positions, not of the observations.
    """
    if seed is not None:
        env.set_seed(seed)
    act = policy if policy is not None else env.rand_action
    steps, time_dim = env.config.max_steps, len(env.batch_size)
    rollout = None
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        state = env.reset()
        for t in range(steps):
            state.update(act(state))
            if t == steps - 1:
                step = env.step(state)
            else:
                step, state = env.step_and_maybe_reset(state)
            kept = step if keys is None else step.select(*keys, strict=False)
            if rollout is None:  # the whole rollout at once: steps kept one by one between a big step's temporaries
                # fragment the heap (a 1,000-agent evaluation grew 11 MB a step for 0.7 MB kept), and a stack doubles it
                rollout = kept.unsqueeze(time_dim).expand(*env.batch_size, steps).clone()
            else:
                rollout[(slice(None),) * time_dim + (t,)] = kept
    return rollout


def rollout_bytes(n_envs: int, n_agents: int, max_steps: int, obs_dim: int) -> int:
    """About how many bytes an evaluation of ``n_envs`` episodes needs at its peak: the kept rollout (positions,
    rewards, slots: 28 bytes per agent and step, held about three times over), one step's observations and pairwise distances, the policy's
    hidden activations and one chunk of the metrics' pairwise tensors. Measured against peak RSS in
    ``benchmarks/evaluation_memory.py``."""
    kept = (
        3 * n_envs * max_steps * n_agents * 28
    )  # the steps, their stack and the metrics' gathers of them (circle-100, 1,000 episodes, 400 steps: 4.48 GiB measured)
    step = n_envs * n_agents * (8 * n_agents + 4 * obs_dim + 4 * 3 * 256)
    pairs = min(METRIC_CHUNK_ELEMENTS, n_envs * max_steps * n_agents**2) * 4 * 10  # ten float tensors of one chunk
    return kept + step + pairs + 750 * 2**20  # + the interpreter, torch, matplotlib and the figures (circle-100, 100 episodes: 1.48 GiB measured)


def available_bytes(device: torch.device) -> int:
    """Free memory on ``device``: the GPU's free memory, or the kernel's MemAvailable."""
    if device.type == "cuda":
        return torch.cuda.mem_get_info(device)[0]
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemAvailable:"):
            return int(line.split()[1]) * 1024
    return 2**62  # no /proc (not Linux): no refusal


#: the estimate is no upper bound: circle-100 x 1,000 episodes x 400 steps peaked at 4.48 and 5.08 GiB (two policies)
#: against its 4.85; a request is let through only with this much headroom over the estimate
FIT_MARGIN = 1.25


def check_fits(config: Config, n_agents: int, obs_dim: int, device: torch.device, max_steps: int | None = None) -> None:
    """``ConfigError`` in one line when the evaluation asked for cannot fit in this machine's free memory;
    ``max_steps``: the episodes' time limit (default ``env.max_steps``, a number)."""
    max_steps = config.env.max_steps if max_steps is None else max_steps
    need = FIT_MARGIN * rollout_bytes(config.eval.episodes, n_agents, max_steps, obs_dim)
    free = available_bytes(device)
    if need > free:
        fits = max(1, int(config.eval.episodes * free / need))
        raise ConfigError(
            f"eval.episodes = {config.eval.episodes} of {n_agents} agents for {max_steps} steps need about "
            f"{need / 2**30:.1f} GiB and {device} has {free / 2**30:.1f} GiB free: evaluate at most about {fits} episodes"
        )


# ------------------------------------------------------------------------------------ a training batch


def mean_over_seeds(per_seed: list[dict[str, float]]) -> dict[str, float]:
    """Each metric's mean over the seeds' evaluations (one seed: its own)."""
    return {name: sum(m[name] for m in per_seed) / len(per_seed) for name in per_seed[0]}


def episode_stats(batch) -> dict[str, float]:
    """Means over the episodes that ended in a collected batch ``(E, T)``: return, length, formation reached (where known)."""
    ended = batch["next", "done"].squeeze(-1)
    if not ended.any():
        return {}
    stats = {
        "train/episode_return": batch["next", "agents", "episode_reward"].mean(-2).squeeze(-1)[ended].mean().item(),
        "train/episode_length": batch["next", "step_count"].squeeze(-1)[ended].float().mean().item(),
    }
    if ("next", "formation_reached") in batch.keys(True):  # not in a VMAS scenario of VMAS's own
        stats["train/formation_reached"] = batch["next", "formation_reached"].squeeze(-1)[ended].float().mean().item()
    return stats
