"""BenchMARL's algorithms on our formation task and on VMAS ``navigation``, one run per call.

Runs in BenchMARL's own venv (``benchmarks/benchmarl/compare.sh`` builds it: BenchMARL 1.5.2 pins
torchrl < 0.12, the project uses 0.15), with this repository on ``PYTHONPATH``: our ``FormationEnv``
is plain TorchRL ``EnvBase`` and runs on torchrl 0.11 unchanged (``check_env_specs`` passes).

    python benchmarks/benchmarl/peers.py --task formation --algorithm mappo --settings default \
        --frames 300000 --seed 0 --out outputs/peers/benchmarl_formation_mappo_default_s0

Writes ``result.json`` in ``--out``: frames, wall seconds, frames/s, and the final policy's
deterministic evaluation. On the formation task that evaluation is ours exactly: the 1,000
seeded episodes of ``evaluate.py`` (``eval.seed``), strict success from ``formation.evaluation.metrics``.

``--settings default`` is BenchMARL's YAML defaults with nothing changed but the frame budget and
logging. ``--settings ppo-settings`` (on-policy only) translates our PPO config
(``conf/algo/mappo.yaml``) into BenchMARL's keys: 64 envs x 50 steps per batch, 10 epochs of
~4,096-agent-transition minibatches, lr 3e-4, GAE lambda 0.95, grad-norm clip 1, rewards x 0.1.
``--settings tuned`` is that plus our network (``conf/model/mlp.yaml``: 128 x 128 ReLU instead of
BenchMARL's 256 x 256 Tanh, whose units saturate on our unnormalised observations).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(Path(__file__).resolve().parent)]

from benchmarl.algorithms import IddpgConfig, IppoConfig, MaddpgConfig, MappoConfig  # noqa: E402
from benchmarl.environments import VmasTask  # noqa: E402
from benchmarl.environments.common import TaskClass  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models.mlp import MlpConfig  # noqa: E402
from table import cpu_name  # noqa: E402
from torchrl.data import Composite  # noqa: E402
from torchrl.envs import RewardScaling, RewardSum, TransformedEnv  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "maddpg": MaddpgConfig, "iddpg": IddpgConfig}
ON_POLICY = ("mappo", "ippo")
TUNED = ("ppo-settings", "tuned")
EVAL_EPISODES_NAVIGATION = 200
EVAL_SEED_NAVIGATION = 2024


def formation_config(overrides: list[str]):
    """Our typed ``Config`` composed from ``conf/`` (``make train``'s config plus ``overrides``)."""
    from hydra import compose, initialize_config_dir

    from formation.cli.store import as_config, register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        return as_config(compose("config", overrides=overrides))


class FormationTask(TaskClass):
    """Our ``FormationEnv`` as a BenchMARL task: one group ``agents``, the policy sees
    ``("agents", "observation")`` only (positions and the per-agent reward terms stay info)."""

    def __init__(self, overrides: list[str], reward_scale: float = 1.0):
        super().__init__(name="formation", config={"overrides": list(overrides), "reward_scale": reward_scale})
        self.formation_cfg = formation_config(overrides)

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        from formation.envs.native import make_env

        cfg = self.formation_cfg
        return lambda: make_env(cfg, num_envs=num_envs, seed=seed, device=device)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env) -> bool:
        return False

    def max_steps(self, env) -> int:
        return self.formation_cfg.env.max_steps

    def group_map(self, env):
        return {"agents": [f"agent_{i}" for i in range(env.n_agents)]}

    def observation_spec(self, env) -> Composite:
        spec = env.full_observation_spec_unbatched
        return Composite(agents=Composite(observation=spec["agents", "observation"].clone(), shape=spec["agents"].shape))

    def info_spec(self, env):
        return None

    def state_spec(self, env):
        return None

    def action_spec(self, env) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env):
        return None

    def get_env_transforms(self, env):
        scale = self.config["reward_scale"]
        return [] if scale == 1.0 else [RewardScaling(loc=0.0, scale=scale, in_keys=[("agents", "reward")])]

    @staticmethod
    def env_name() -> str:
        return "formation"


def experiment_config(args, out: Path) -> ExperimentConfig:
    cfg = ExperimentConfig.get_from_yaml()
    cfg.loggers = ["csv"]
    cfg.render = False
    cfg.create_json = False
    cfg.checkpoint_interval = 0
    cfg.checkpoint_at_end = False
    cfg.save_folder = str(out)
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    if args.settings in TUNED:  # our PPO's settings (conf/algo/mappo.yaml) in BenchMARL's keys
        ours = our_ppo_config(args)
        cfg.on_policy_n_envs_per_worker = ours.env.num_envs
        cfg.on_policy_collected_frames_per_batch = ours.env.num_envs * ours.algo.rollout_steps
        cfg.on_policy_minibatch_size = math.ceil(ours.algo.minibatch_size / ours.formation.n_agents)
        cfg.on_policy_n_minibatch_iters = round(ours.algo.epochs * cfg.on_policy_collected_frames_per_batch / cfg.on_policy_minibatch_size)
        cfg.lr = ours.algo.lr
        cfg.clip_grad_val = ours.algo.max_grad_norm
    batch = cfg.on_policy_collected_frames_per_batch if args.algorithm in ON_POLICY else cfg.off_policy_collected_frames_per_batch
    cfg.max_n_frames = math.ceil(args.frames / batch) * batch
    cfg.evaluation_interval = batch * max(1, round(60_000 / batch))  # BenchMARL's own 10-episode curve
    return cfg


def our_ppo_config(args):
    """Our ``algo=mappo`` config on this task: the source of ``--settings ppo-settings`` / ``tuned``."""
    return formation_config([*args.formation_overrides, "algo=mappo"])


def model_config(args) -> MlpConfig:
    """BenchMARL's MLP (256 x 256 Tanh), or ours with ``--settings tuned``."""
    model = MlpConfig.get_from_yaml()
    if args.settings == "tuned":
        from formation.config.schema import ModelConfig

        ours = ModelConfig()
        model.num_cells = list(ours.actor_cells)
        model.activation_class = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "elu": torch.nn.ELU}[ours.activation]
    return model


def make_task(args):
    if args.task == "formation":
        scale = our_ppo_config(args).algo.reward_scale if args.settings in TUNED else 1.0
        return FormationTask(args.formation_overrides, reward_scale=scale)
    task = VmasTask.NAVIGATION.get_from_yaml()
    return task


@torch.no_grad()
def evaluate(args, task, policy) -> dict[str, float]:
    """The final policy, deterministic: our 1,000 scenarios (formation) or 200 seeded episodes (navigation)."""
    if args.task == "formation":
        from formation.envs.native import make_env
        from formation.evaluation.metrics import task_metrics  # not formation.evaluation.evaluate: it imports our torchrl-0.15 algorithms

        cfg = task.formation_cfg
        env = make_env(cfg, num_envs=cfg.eval.episodes, seed=cfg.eval.seed)
        env.set_seed(cfg.eval.seed)  # what evaluate.py's run_episodes does
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            rollout = env.rollout(cfg.env.max_steps, policy, break_when_any_done=False, auto_reset=True)
        metrics = {name: float(values.nanmean()) for name, values in task_metrics(rollout, env.task).items()}
        note = "the policy outputs NaN (its losses went NaN in training)" if rollout["agents", "action"].isnan().any() else ""
        return {"episodes": cfg.eval.episodes, "eval_return": metrics.pop("episode_return"), **metrics, "note": note}
    env = TransformedEnv(
        task.get_env_fun(EVAL_EPISODES_NAVIGATION, True, EVAL_SEED_NAVIGATION, "cpu")(),
        RewardSum(in_keys=[("agents", "reward")], out_keys=[("agents", "episode_reward")]),
    )
    env.set_seed(EVAL_SEED_NAVIGATION)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(task.max_steps(env), policy, break_when_any_done=False)
    done = rollout["next", "done"].squeeze(-1)
    done[:, -1] = True  # an episode still running at the end counts with what it has
    returns = rollout["next", "agents", "episode_reward"].mean((-2, -1))[done]
    return {"episodes": int(done.sum()), "eval_return": float(returns.mean())}


def settings_label(args) -> str:
    """``--settings`` plus what ``--scale-min`` / ``--entropy-coef`` changed, for the table."""
    extras = [f"scale >= {args.scale_min:g}"] if args.scale_min is not None else []
    extras += [f"entropy {args.entropy_coef:g}"] if args.entropy_coef is not None else []
    return ", ".join([args.settings, *extras])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=("formation", "navigation"), required=True)
    parser.add_argument("--algorithm", choices=tuple(ALGORITHMS), required=True)
    parser.add_argument("--settings", choices=("default", *TUNED), default="default")
    parser.add_argument("--frames", type=int, required=True, help="frame budget (env steps x sub-envs, as ours)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--formation-overrides", nargs="*", default=[], help="our Hydra overrides (default: make train's config)")
    parser.add_argument(
        "--scale-min",
        type=float,
        default=None,
        help="mappo / ippo: a floor on the policy's scale (BenchMARL's biased_softplus keeps 0.01 by default)",
    )
    parser.add_argument(
        "--entropy-coef",
        type=float,
        default=None,
        help="mappo / ippo: an entropy bonus (BenchMARL's default 0.0); keeps the policy from saturating its tanh",
    )
    args = parser.parse_args()
    if args.settings in TUNED and (args.algorithm not in ON_POLICY or args.task != "formation"):
        parser.error(f"--settings {args.settings} exists for mappo / ippo on the formation task only")
    if args.scale_min is not None and (args.algorithm not in ON_POLICY or not 0 < args.scale_min < 1):
        parser.error(f"--scale-min {args.scale_min}: a number in (0, 1), for mappo / ippo only")
    if args.entropy_coef is not None and (args.algorithm not in ON_POLICY or args.entropy_coef < 0):
        parser.error(f"--entropy-coef {args.entropy_coef}: a number >= 0, for mappo / ippo only")
    torch.set_num_threads(args.threads)
    os.environ.setdefault("WANDB_MODE", "offline")
    args.out.mkdir(parents=True, exist_ok=True)

    task = make_task(args)
    algorithm = ALGORITHMS[args.algorithm].get_from_yaml()
    if args.settings in TUNED:
        algorithm.lmbda = our_ppo_config(args).algo.gae_lambda
    if args.scale_min is not None:  # torchrl's mapping "biased_softplus_<bias>_<min>": scale = softplus(x + b) + min
        algorithm.scale_mapping = f"biased_softplus_1.0_{args.scale_min}"
    if args.entropy_coef is not None:
        algorithm.entropy_coef = args.entropy_coef
    config = experiment_config(args, args.out)
    experiment = Experiment(
        task=task, algorithm_config=algorithm, model_config=model_config(args), critic_model_config=model_config(args), seed=args.seed, config=config
    )
    start = time.perf_counter()
    experiment.run()
    wall = time.perf_counter() - start
    result = {
        "side": "benchmarl",
        "task": args.task,
        "algorithm": args.algorithm,
        "seed": args.seed,
        "settings": settings_label(args),
        "frames": experiment.total_frames,
        "wall_s": wall,
        "frames_per_s": experiment.total_frames / wall,
        "threads": args.threads,
        "cpu": cpu_name(),
        **evaluate(args, task, experiment.policy),
    }
    (args.out / "result.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
