"""How far knowing the slots gets you: every agent flies straight to its slot at full speed.

    .venv/bin/python experiments/slot_oracle.py [--formation diamond] [--agents 10] [--episodes 1000]

Slots are the formation's offsets about the goal, rotated by the best-fit rotation (``fit``) or
not (``world``), exactly as the slot term (``reward.c_slot``) defines them. Same scenarios and metrics as
``evaluate.py`` (seed 2024). On diamond-10 the paths cross: many contacts, no strict success.
"""

import argparse

import torch
from tensordict.nn import TensorDictModule

from formation.config.paper import paper_env, paper_reward
from formation.envs.native import FormationEnv
from formation.evaluation.evaluate import run_episodes
from formation.evaluation.metrics import task_metrics
from formation.task.reward import slot_targets
from formation.task.shapes import make_formation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--formation", default="diamond")
    parser.add_argument("--agents", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--max-steps", type=int, default=150)
    args = parser.parse_args()
    team = paper_reward(name="team", c_f=-1.0, c_g=-1.0, goal_bonus="team", termination="ring_and_formation")
    for fit in (True, False):
        env = FormationEnv(
            make_formation(args.formation, args.agents), paper_env(), team, num_envs=args.episodes, max_steps=args.max_steps, seed=2024
        )
        offsets, dt, v_max = env.formation.offsets, env.config.dt, env.config.v_max

        def fly_to_slot(positions, goal, offsets=offsets, fit=fit, dt=dt, v_max=v_max):  # this iteration's values
            velocity = (slot_targets(positions, goal, offsets, fit_rotation=fit) - positions) / dt
            speed = torch.linalg.vector_norm(velocity, dim=-1, keepdim=True)
            return velocity * (v_max / speed.clamp_min(1e-9)).clamp(max=1.0)

        policy = TensorDictModule(fly_to_slot, in_keys=[("agents", "position"), "goal"], out_keys=[("agents", "action")])
        rollout = run_episodes(env, policy, seed=2024)
        metrics = task_metrics(rollout, env.task)
        summary = ", ".join(f"{k} {float(v.nanmean()):.3g}" for k, v in metrics.items())
        print(f"{args.formation}-{args.agents}, slots {'fit' if fit else 'world'}: {summary}")


if __name__ == "__main__":
    main()
