"""Is the critic right where the team comes to rest? Move resting agents toward their slots and see what they earn.

    .venv/bin/python docs/rest_return.py outputs/<run>/seed_<k>/checkpoints/<ckpt>.pt [--slots 0 5] [--t0 110] [--horizon 40]

The checkpoint's actor plays ``evaluate.py``'s seeded scenarios (``eval.seed``) for ``--t0`` steps. Then every agent
of ``--slots`` (all when not given) that rests more than ``--off`` from its slot is moved by each distance in
``--shifts`` toward its slot (negative: away), and the policy plays on for ``--horizon`` steps. Printed: those agents' own discounted reward over that horizon (gamma 0.99) for each shift, against none.
A return that rises toward the slot while ``docs/critic_at_rest.py`` finds the critic's action gradient pointing
away says that the critic, not the reward, keeps the agents off their slots. World-frame slots only
(``reward.slot_frame=world``); one-seed checkpoints (each ``seed_<k>/`` of a stacked run).
"""

import argparse
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torchrl.envs.utils import ExplorationType, set_exploration_type

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from formation.checkpoint import load_checkpoint  # noqa: E402
from formation.cli import load_config  # noqa: E402
from formation.config import SlotFrame, register_configs  # noqa: E402
from formation.env import make_env  # noqa: E402
from formation.models import load_policy, make_actor  # noqa: E402
from formation.reward import slot_targets  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint")
    parser.add_argument("--slots", type=int, nargs="*", default=None, help="slot indices to move (default: all)")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--t0", type=int, default=110, help="steps played before the move (the team at rest)")
    parser.add_argument("--horizon", type=int, default=40)
    parser.add_argument("--off", type=float, default=0.15, help="only agents farther than this from their slot move")
    parser.add_argument("--shifts", type=float, nargs="+", default=[-0.1, 0.05, 0.1])
    parser.add_argument("--gamma", type=float, default=0.99)
    args = parser.parse_args()
    register_configs()
    torch.set_num_threads(1)
    state = load_checkpoint(args.checkpoint)
    config = load_config(OmegaConf.create(state["config"]))
    if SlotFrame(config.reward.slot_frame) is SlotFrame.fit:
        raise SystemExit(f"{args.checkpoint}: needs world-frame slots (reward.slot_frame=world)")
    if args.t0 + args.horizon > config.env.max_steps:
        raise SystemExit(f"--t0 {args.t0} + --horizon {args.horizon} exceed the episode's {config.env.max_steps} steps")
    env = make_env(config, num_envs=args.episodes, seed=config.eval.seed)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model, env.device)
    load_policy(actor, state["actor"])
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        env.set_seed(config.eval.seed)
        played = env.rollout(args.t0, actor, break_when_any_done=False)
        # the rest state, kept to start every continuation from it (the env's own state: FormationEnv holds it)
        start, positions, steps, team = played[:, -1]["next"].clone(), env._positions.clone(), env._steps.clone(), env.team
        n = env.n_agents
        slot_of = played["agents", "slot"][:, 0] if ("agents", "slot") in played.keys(True) else torch.arange(n).expand(len(steps), n)
        to_slot = slot_targets(positions, env._goal, team.offsets, None, False) - positions  # (E, N, 2)
        distance = torch.linalg.vector_norm(to_slot, dim=-1)
        chosen = torch.ones_like(distance, dtype=torch.bool) if args.slots is None else (slot_of.unsqueeze(-1) == torch.tensor(args.slots)).any(-1)
        moved = chosen & (distance > args.off)
        if not moved.any():
            raise SystemExit(f"no agent of slots {args.slots} rests more than {args.off} off its slot at step {args.t0}")
        unit = to_slot / distance.unsqueeze(-1).clamp_min(1e-9)
        print(f"{args.checkpoint}: {int(moved.sum())} agents more than {args.off} off at step {args.t0} "
              f"(mean distance {distance[moved].mean():.3f})\n")
        print("| moved toward the slot by | their discounted return over the horizon | difference to no move | share of agents better off |")
        print("|---:|---:|---:|---:|")
        returns = {}
        for shift in [0.0, *args.shifts]:
            env._positions, env._steps = positions + shift * unit * moved.unsqueeze(-1), steps.clone()
            td = start.clone()
            td.set(("agents", "observation"), env.task.observe(env._positions, env._goal, env._obstacles, env._rng, None, team))
            rollout = env.rollout(args.horizon, actor, auto_reset=False, tensordict=td, break_when_any_done=False)
            reward = rollout["next", "agents", "reward"].squeeze(-1)  # (E, H, N)
            returns[shift] = (reward * args.gamma ** torch.arange(reward.shape[1]).view(1, -1, 1)).sum(1)[moved]
            gain = returns[shift] - returns[0.0]
            print(f"| {shift:+.2f} | {returns[shift].mean():.3f} | {gain.mean():+.3f} | {(gain > 0).float().mean():.2f} |")


if __name__ == "__main__":
    main()
