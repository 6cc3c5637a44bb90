"""What the critic says where a team comes to rest: does it ask the agent to move to its slot?

    .venv/bin/python docs/critic_at_rest.py outputs/<run>/checkpoints/frames_<F>.pt --member K [--episodes 200]

For seed ``K`` of a stacked run's checkpoint (the run-level one: it holds the critics), the deployed actor
plays ``evaluate.py``'s seeded scenarios. At the last step of every episode, for each agent more than
``--off`` from its slot (in its observation, ``s_i - p_i``), with both twin critics (their mean):

* ``cos(dQ/da, to slot)``: the direction the critic's action gradient points, against the slot's;
  1 = the critic asks to move to the slot, 0 = sideways, -1 = away;
* ``Q(to slot) - Q(actor)``: the value of stepping onto the slot (``(s_i - p_i) / dt``, clipped to v_max)
  minus the value of the deployed action; > 0: the critic knows better than the actor;
* ``Q(online) - Q(deployed)``: the same for the online actor's action (the one the critic trains).

Rows per slot role (``--per-slot``) or pooled. A critic that asks for the slot while the actor rests beside
it is an actor that lags its critic; a critic that values the rest beside the slot is a critic that is wrong there.
"""

import argparse
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from formation.checkpoint import load_checkpoint  # noqa: E402
from formation.cli import load_config  # noqa: E402
from formation.config import register_configs  # noqa: E402
from formation.env import make_env  # noqa: E402
from formation.evaluation import run_episodes  # noqa: E402
from formation.models import ACTIVATIONS, make_actor  # noqa: E402
from formation.task import OBSERVED_SLOT  # noqa: E402


def member_mlp(params: dict, prefix: str, k: int, q: int | None = None):
    """Seed ``k``'s layers (critic ``q`` of the twins) of a seed-stacked MLP's state: ``[(W, b), ...]``.
    Written out as matmuls: a diagnostic needs the critic as a function of the action, not as a module."""
    layers, i = [], 0
    while f"{prefix}weights.{i}" in params:
        w, b = params[f"{prefix}weights.{i}"], params[f"{prefix}biases.{i}"]
        layers.append((w[q, k] if q is not None else w[k], b[q, k] if q is not None else b[k]))
        i += 1
    return layers


def forward(layers, x: torch.Tensor, activation) -> torch.Tensor:
    for i, (w, b) in enumerate(layers):
        x = x @ w.T + b
        if i < len(layers) - 1:
            x = activation(x)
    return x


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint")
    parser.add_argument("--member", type=int, required=True)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--off", type=float, default=0.15, help="agents farther than this from their slot are counted")
    parser.add_argument("--per-slot", action="store_true")
    args = parser.parse_args()
    register_configs()
    torch.set_num_threads(1)
    state = load_checkpoint(args.checkpoint)
    config = load_config(OmegaConf.create(state["config"]))
    act = ACTIVATIONS[config.model.activation]()
    k = args.member
    env = make_env(config, num_envs=args.episodes, seed=config.eval.seed)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model, env.device)
    deployed = member_mlp(state["actor"], "module.0.module.", k)
    online = member_mlp(state["online_actor"], "module.0.module.", k) if "online_actor" in state else deployed
    own = actor.state_dict()  # a plain actor's keys: module.0.module.params.<2 i>.weight / .bias, then the bounds
    for i, (w, b) in enumerate(deployed):
        own[f"module.0.module.params.{2 * i}.weight"], own[f"module.0.module.params.{2 * i}.bias"] = w, b
    actor.load_state_dict(own)
    rollout = run_episodes(env, actor, seed=config.eval.seed)
    obs = rollout["agents", "observation"][:, -1]  # (E, N, D)
    action = rollout["agents", "action"][:, -1]  # (E, N, 2)
    slot_of = rollout["agents", "slot"][:, 0] if ("agents", "slot") in rollout.keys(True) else None
    v_max, dt = config.env.v_max, config.env.dt
    critics = [member_mlp(state["loss"], "qvalue_network_params.module.1.module.", k, q) for q in range(2)]

    def q_value(a: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, a], dim=-1)
        return torch.stack([forward(c, x, act) for c in critics]).mean(0).squeeze(-1)  # (E, N)

    a = action.clone().requires_grad_(True)
    grad, = torch.autograd.grad(q_value(a).sum(), a)
    with torch.no_grad():
        to_slot = obs[..., OBSERVED_SLOT]  # (E, N, 2) in the observation's frame, as is the action
        dist = torch.linalg.vector_norm(to_slot, dim=-1)
        step = to_slot / dt
        step = step * (v_max / torch.linalg.vector_norm(step, dim=-1, keepdim=True).clamp_min(v_max))
        cos = torch.nn.functional.cosine_similarity(grad, to_slot, dim=-1)
        gain_slot = q_value(step) - q_value(action)
        online_action = torch.tanh(forward(online, obs, act)) * v_max
        gain_online = q_value(online_action) - q_value(action)
        cos_online = torch.nn.functional.cosine_similarity(online_action - action, to_slot, dim=-1)
        off = dist > args.off
        groups = {"all off": off}
        if args.per_slot:
            n = obs.shape[1]
            slots = slot_of if slot_of is not None else torch.arange(n).expand_as(dist)
            groups = {f"slot {s}": off & (slots == s) for s in range(n)}
        print(f"{args.checkpoint} member {k}: {off.float().sum(-1).mean():.2f} agents per episode > {args.off} off "
              f"(mean distance of those {dist[off].mean():.3f}); speed commanded {torch.linalg.vector_norm(action[off], dim=-1).mean():.3f}\n")
        print("| agents | count | distance | cos(dQ/da, to slot) | abs dQ/da | Q(to slot) - Q(actor) | share > 0 | Q(online) - Q(deployed) | cos(online - deployed, to slot) |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for name, mask in groups.items():
            if mask.sum() == 0:
                continue
            print(f"| {name} | {int(mask.sum())} | {dist[mask].mean():.3f} | {cos[mask].mean():+.2f} | "
                  f"{torch.linalg.vector_norm(grad[mask], dim=-1).mean():.3f} | {gain_slot[mask].mean():+.4f} | "
                  f"{(gain_slot[mask] > 0).float().mean():.2f} | {gain_online[mask].mean():+.4f} | {cos_online[mask].mean():+.2f} |")


if __name__ == "__main__":
    main()
