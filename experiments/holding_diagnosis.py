"""How a policy holds its formation at the end of an episode: still, jittering, or stalled off its slot.

    .venv/bin/python experiments/holding_diagnosis.py outputs/<run>/seed_*/checkpoints/last.pt [--episodes 200]
    .venv/bin/python experiments/holding_diagnosis.py outputs/generalist_v3_seeds3/seed_*/checkpoints/last.pt \
        --team "formation=v formation.n_agents=7"        # a slot policy on a fixed team of its choice
    .venv/bin/python experiments/holding_diagnosis.py outputs/amd_d10_seeds5/seed_1/checkpoints/last.pt --per-slot

For each checkpoint, on ``evaluate.py``'s seeded scenarios (``eval.seed``, the run's own config),
at the last step of every episode:

* ``oscillating``: agents that flip between two points (moved > 0.1 in the last step, but within
  0.02 of where they were two steps before): a period-2 limit cycle of the deterministic policy;
* ``moving``: agents still commanding a speed > 0.5 (v_max = 2);
* ``stalled``: agents more than 0.4 from their slot (the slot term's: assigned and oriented as the run's config says) that command
  a speed < 0.1: parked off their place;
* ``mean slot error``, ``worst slot error``: the mean and the largest distance of an agent to its
  slot (d_wp = 0.5 bounds the edges and rings; slot errors below d_wp / 2 imply both);
* ``worst edge error``: the largest | |p_i - p_j| - A_FM_ij | over the formation's edges: slot errors
  that move the team as one (a translated formation) leave it small, independent ones do not.

``--per-slot`` adds, for each slot of the formation, the agents' mean final distance to it, the
share of episodes that end more than 0.4 from it, and the mean offset toward the goal (a policy
that stalls beside one slot in every episode shows up here).

``--per-agent`` adds, for each agent, its mean final ring error | |p_i - g| - A_GFM_i |, the share of
episodes it ends outside its ring (> d_wp), the share in which one of its formation edges ends
outside d_wp, and its mean slot error. It works with fitted slots too (V-3's ``slot_frame=fit``):
it says which condition a failing team misses, and whose.

Means per episode. Single-seed checkpoints only (each ``seed_<k>/`` of a ``run.seeds`` run).
"""

import argparse

import torch
from generalist_scaling import team_config  # noqa: E402  (this folder)
from omegaconf import OmegaConf

from formation.algorithms.networks import load_policy, make_actor
from formation.cli.entry import load_config
from formation.cli.store import register_configs
from formation.config.schema import SlotFrame
from formation.envs.native import make_env
from formation.evaluation.evaluate import run_episodes
from formation.runs.checkpoint import load_checkpoint
from formation.task.reward import goal_distances, pairwise_distances, slot_errors


def play(state: dict, config, episodes: int):
    """The checkpoint's actor on ``evaluate.py``'s seeded scenarios (``eval.seed``): the env, the rollout
    ``(E, T)`` and each episode's team (slots as assigned, greedy or fixed)."""
    env = make_env(config, num_envs=episodes, seed=config.eval.seed)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model, env.device)
    load_policy(actor, state["actor"])
    rollout = run_episodes(env, actor, seed=config.eval.seed, keys=None)  # with the actions
    slot_of = rollout["agents", "slot"][:, 0] if ("agents", "slot") in rollout.keys(True) else None  # greedy assignment
    return env, rollout, env.task.episode_team(None, slot_of)


def diagnose(path: str, episodes: int, team_overrides: str | None = None, per_slot: bool = False, per_agent: bool = False) -> dict:
    state = load_checkpoint(path)
    if team_overrides:
        config = team_config(state["config"], team_overrides, episodes, state["config"]["eval"]["seed"])
    else:
        config = load_config(OmegaConf.create(state["config"]))
    if per_slot and SlotFrame(config.reward.slot_frame) is SlotFrame.fit:
        raise SystemExit(f"{path}: --per-slot needs world-frame slots (reward.slot_frame=world): fitted slots turn with the team")
    env, rollout, team = play(state, config, episodes)
    positions = rollout["next", "agents", "position"]  # (E, T, N, 2)
    last_step = torch.linalg.vector_norm(positions[:, -1] - positions[:, -2], dim=-1)  # (E, N)
    two_back = torch.linalg.vector_norm(positions[:, -1] - positions[:, -3], dim=-1)
    speed = torch.linalg.vector_norm(rollout["agents", "action"][:, -1], dim=-1)
    slot_of = rollout["agents", "slot"][:, 0] if ("agents", "slot") in rollout.keys(True) else None  # greedy assignment
    fit = SlotFrame(config.reward.slot_frame) is SlotFrame.fit
    slot_error = slot_errors(positions[:, -1], rollout["goal"][:, -1], team.offsets, None, fit)
    edge_error = (pairwise_distances(positions[:, -1]) - team.a_fm).abs().masked_fill(~team.edges, 0.0)  # (E, N, N)
    per_episode = lambda flags: flags.sum(-1).float().mean().item()  # noqa: E731
    result = {
        "oscillating": per_episode((last_step > 0.1) & (two_back < 0.02)),
        "moving": per_episode(speed > 0.5),
        "stalled": per_episode((slot_error > 0.4) & (speed < 0.1)),
        "mean slot error": slot_error.mean().item(),
        "worst slot error": slot_error.amax(-1).mean().item(),
        "worst edge error": edge_error.flatten(1).amax(-1).mean().item(),
    }
    if per_slot:
        result["slots"] = slot_table(positions[:, -1], rollout["goal"][:, -1], team.offsets, slot_error, slot_of)
    if per_agent:
        ring_error = (goal_distances(positions[:, -1], rollout["goal"][:, -1]) - team.a_gfm).abs()  # (E, N)
        result["agents"] = agent_table(ring_error, edge_error, slot_error, config.env.d_wp)
    return result


def agent_table(ring_error, edge_error, slot_error, d_wp: float) -> list[tuple[int, float, float, float, float]]:
    """Per agent i: (i, mean final ring error, share of episodes with ring error > d_wp, share with one of its
    edges > d_wp, mean slot error); ``ring_error`` ``(E, N)``, ``edge_error`` ``(E, N, N)`` (0 off the edges),
    ``slot_error`` ``(E, N)``."""
    edge_out = (edge_error > d_wp).any(-1).float().mean(0)  # (N,)
    ring_out = (ring_error > d_wp).float().mean(0)
    return [
        (i, ring_error[:, i].mean().item(), ring_out[i].item(), edge_out[i].item(), slot_error[:, i].mean().item())
        for i in range(ring_error.shape[1])
    ]


def slot_table(positions, goal, offsets, slot_error, slot_of) -> list[tuple[int, float, float, float]]:
    """Per slot k: (k, mean final slot error, share of episodes > 0.4, mean offset toward the goal) of the agents
    flying it; ``positions`` ``(E, N, 2)``, ``goal`` ``(E, 2)``, ``offsets`` ``(E or 1, N, 2)`` each agent's own slot
    offset (world frame, the assignment applied), ``slot_error`` ``(E, N)``, ``slot_of`` ``(E, N)`` each agent's slot
    index, or None (agent i flies slot i)."""
    e, n = slot_error.shape
    slot_of = torch.arange(n).expand(e, n) if slot_of is None else slot_of
    slots = goal.unsqueeze(1) + offsets.expand(e, -1, -1)
    outward = torch.nn.functional.normalize(slots - goal.unsqueeze(1), dim=-1)  # (E, N, 2)
    inward_offset = -((positions - slots) * outward).sum(-1)  # (E, N): + toward the goal
    rows = []
    for k in range(n):  # a table of N rows, not a hot path
        flying = slot_of == k
        rows.append((k, slot_error[flying].mean().item(), (slot_error[flying] > 0.4).float().mean().item(), inward_offset[flying].mean().item()))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--team", default=None, help='a fixed team for a slot policy, e.g. "formation=v formation.n_agents=7"')
    parser.add_argument("--per-slot", action="store_true", help="a table per slot after each checkpoint's row")
    parser.add_argument("--per-agent", action="store_true", help="a table per agent (ring, edges, slot) after each row")
    args = parser.parse_args()
    register_configs()
    torch.set_num_threads(1)
    print("| checkpoint | oscillating / episode | moving / episode | stalled / episode | mean slot error | worst slot error | worst edge error |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    results = {path: diagnose(path, args.episodes, args.team, args.per_slot, args.per_agent) for path in args.checkpoints}
    for path, d in results.items():
        print(
            f"| {path} | {d['oscillating']:.2f} | {d['moving']:.2f} | {d['stalled']:.2f} | {d['mean slot error']:.2f} "
            f"| {d['worst slot error']:.2f} | {d['worst edge error']:.2f} |"
        )
    for path, d in results.items() if args.per_slot else ():
        print(f"\n{path}\n\n| slot | mean slot error | episodes > 0.4 | offset toward the goal |\n|---:|---:|---:|---:|")
        for k, error, share, inward in d["slots"]:
            print(f"| {k} | {error:.2f} | {share:.2f} | {inward:+.2f} |")
    for path, d in results.items() if args.per_agent else ():
        print(f"\n{path}\n\n| agent | mean ring error | ring > d_wp | an edge > d_wp | mean slot error |\n|---:|---:|---:|---:|---:|")
        for i, ring, ring_out, edge_out, slot in d["agents"]:
            print(f"| {i} | {ring:.2f} | {ring_out:.2f} | {edge_out:.2f} | {slot:.2f} |")


if __name__ == "__main__":
    main()
