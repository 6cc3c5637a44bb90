"""Where a slot policy's contacts happen: at the start, on the way, or where one agent already holds its slot.

    .venv/bin/python experiments/contact_diagnosis.py outputs/<run>/seed_0/checkpoints/last.pt \
        --team "formation=circle formation.n_agents=15" [--episodes 200]
    .venv/bin/python experiments/contact_diagnosis.py <ckpt> --team "formation=diamond formation.n_agents=10 eval.noncooperative=[8,9]"

On ``evaluate.py``'s seeded scenarios (``eval.seed``), every pair that counts for success (at least one
cooperative agent, both present) is followed through the episode; each time it comes closer than
d_safe (a contact begins) the contact is put in one class, by the first that fits:

* ``start``: in the first 5 steps (the starts are packed too tightly for the team to spread);
* ``scripted``: one of the two is non-cooperative or failed (the other has to give way);
* ``settled``: one of the two is within d_wp of its own slot (the other flies through a held slot);
* ``en route``: neither is near its slot (two paths cross).

It prints the contacts per episode of each class, the share of episodes with any contact, and the
steps at which contacts begin (median, 90th percentile). Single-seed checkpoints only.
"""

import argparse

import torch
from generalist_scaling import team_config  # noqa: E402  (this folder)
from holding_diagnosis import play  # noqa: E402

from formation.cli.store import register_configs
from formation.config.schema import SlotFrame
from formation.runs.checkpoint import load_checkpoint
from formation.task.reward import pairwise_distances, slot_errors

CLASSES = ("start", "scripted", "settled", "en route")


def contact_classes(positions, goal, team, d_safe: float, d_wp: float, fit: bool, start_steps: int = 5):
    """``positions`` ``(E, T, N, 2)``, ``goal`` ``(E, T, 2)``, ``team`` the episodes' (slots assigned) ->
    ``(begins (K, 3) long [episode, step, class], pairs (E,) contacts per episode)``: one row per contact
    that begins (a counted pair closer than d_safe at step t and not at t - 1)."""
    e, t, n, _ = positions.shape
    close = pairwise_distances(positions) < d_safe  # (E, T, N, N)
    present, active = team.present.expand(e, n), team.active.expand(e, n)  # a fixed team's roles are (N,)
    counted = present.unsqueeze(-1) & present.unsqueeze(-2) & (active.unsqueeze(-1) | active.unsqueeze(-2))
    counted = counted & torch.ones(n, n, dtype=torch.bool, device=positions.device).triu(1)  # (E, N, N) each pair once
    close = close & counted.unsqueeze(1)
    begins = close & ~torch.cat([torch.zeros_like(close[:, :1]), close[:, :-1]], dim=1)  # (E, T, N, N)
    offsets = team.offsets.expand(e, n, 2).unsqueeze(1).expand(e, t, n, 2)
    on_slot = slot_errors(positions, goal, offsets, None, fit) < d_wp  # (E, T, N)
    passive = ~active & present  # (E, N) scripted or failed
    idx = begins.nonzero()  # (K, 4): episode, step, i, j
    ep, step, i, j = idx.unbind(-1)
    cls = torch.full_like(ep, CLASSES.index("en route"))
    settled = on_slot[ep, step, i] | on_slot[ep, step, j]
    cls = torch.where(settled, CLASSES.index("settled"), cls)
    cls = torch.where(passive[ep, i] | passive[ep, j], CLASSES.index("scripted"), cls)
    cls = torch.where(step < start_steps, CLASSES.index("start"), cls)
    return torch.stack([ep, step, cls], -1), begins.flatten(1).sum(-1)


def diagnose(path: str, team_overrides: str, episodes: int) -> dict:
    state = load_checkpoint(path)
    config = team_config(state["config"], team_overrides, episodes, state["config"]["eval"]["seed"])
    env, rollout, team = play(state, config, episodes)
    positions = rollout["next", "agents", "position"]
    fit = SlotFrame(config.reward.slot_frame) is SlotFrame.fit
    begins, per_episode = contact_classes(positions, rollout["goal"], team, config.env.d_safe, config.env.d_wp, fit)
    result = {c: (begins[:, 2] == k).sum().item() / episodes for k, c in enumerate(CLASSES)}
    result["episodes with a contact"] = (per_episode > 0).float().mean().item()
    steps = begins[:, 1].float()
    result["median step"] = steps.median().item() if len(steps) else float("nan")
    result["p90 step"] = steps.quantile(0.9).item() if len(steps) else float("nan")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--team", required=True, help='a fixed team, e.g. "formation=circle formation.n_agents=15"')
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    register_configs()
    torch.set_num_threads(1)
    print(f"team: {args.team}\n")
    print("| checkpoint | " + " | ".join(f"{c} / episode" for c in CLASSES) + " | episodes with a contact | median step | p90 step |")
    print("|---|" + "---:|" * (len(CLASSES) + 3))
    for path in args.checkpoints:
        d = diagnose(path, args.team, args.episodes)
        print(
            f"| {path} | "
            + " | ".join(f"{d[c]:.2f}" for c in CLASSES)
            + f" | {d['episodes with a contact']:.2f} | {d['median step']:.0f} | {d['p90 step']:.0f} |"
        )


if __name__ == "__main__":
    main()
