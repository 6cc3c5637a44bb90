"""How hard a slot policy pulls each agent to its slot where the team comes to rest.

    .venv/bin/python docs/rest_pull.py outputs/<run>/seed_*/checkpoints/last.pt [--episodes 200]

For each checkpoint (``env.observation=slot``, the goal observed), on ``evaluate.py``'s seeded scenarios
(``eval.seed``), at the last step of every episode: the Jacobian of the actor's pre-tanh output
(``("agents", "param")``, after ``model.slot_gain``'s pull if the run has one) with respect to the observed
slot ``s_i - p_i`` (observation entries 2-3). ``pull`` is the mean of its diagonal: the pre-tanh push toward
the slot per unit of slot error (the action is ``v_max tanh(param)``). A gain of g moves an agent e from its
slot by about ``dt v_max g e`` per step; a pull near 0 leaves the agent wherever it stopped. Also the mean
slot error and the mean norm of the pre-tanh output there (what the policy commands at rest).
"""

import argparse

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from holding_diagnosis import play  # noqa: E402  (this folder)
from formation.checkpoint import load_checkpoint
from formation.cli import load_config
from formation.config import ObservationMode
from formation.models import load_policy, make_actor
from formation.task import OBSERVED_SLOT


def rest_pull(path: str, episodes: int) -> dict:
    state = load_checkpoint(path)
    config = load_config(OmegaConf.create(state["config"]))
    if ObservationMode(config.env.observation) is not ObservationMode.slot or not config.env.observe_goal:
        raise SystemExit(f"{path}: needs a slot policy that observes the goal (its slot at observation entries 2-3)")
    env, rollout, _ = play(state, config, episodes)
    observation = rollout["agents", "observation"][:, -1].clone().requires_grad_(True)  # (E, N, D)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model, env.device)
    load_policy(actor, state["actor"])
    param = actor(TensorDict({("agents", "observation"): observation}, [observation.shape[0]]))["agents", "param"]  # (E, N, 2)
    diagonal = [torch.autograd.grad(param[..., i].sum(), observation, retain_graph=True)[0][..., OBSERVED_SLOT][..., i] for i in range(2)]
    slot = observation.detach()[..., OBSERVED_SLOT]
    return {
        "pull": torch.stack(diagonal, -1).mean().item(),
        "mean slot error": torch.linalg.vector_norm(slot, dim=-1).mean().item(),
        "pre-tanh output": torch.linalg.vector_norm(param.detach(), dim=-1).mean().item(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    rows = [(path, rest_pull(path, args.episodes)) for path in args.checkpoints]
    keys = list(rows[0][1])
    print("| checkpoint | " + " | ".join(keys) + " |")
    print("|---|" + "---:|" * len(keys))
    for path, row in rows:
        print(f"| {path} | " + " | ".join(f"{row[k]:.3f}" for k in keys) + " |")


if __name__ == "__main__":
    main()
