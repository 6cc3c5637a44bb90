"""Collection FPS and TD3 gradient updates/s at the default sizes, against the CPU's matmul rate.

    .venv/bin/python benchmarks/train_throughput.py [overrides ...]      # e.g. formation=diamond

Builds the default training setup (conf/config.yaml plus the given Hydra overrides), then measures
in one run, interleaved: a 1024^3 fp32 matmul (the machine's ceiling), collection with the actor
in the loop, and `Trainer.update` (TorchRL's TD3Loss, clipped double-Q, delayed actor). FLOPs per
update are counted from the layer sizes: critic step = online twin forward + backward (3 x 2 Fc)
plus target actor and twin target critics (Fa + 2 Fc); actor step (every policy_delay) = actor
forward + backward (3 Fa) plus both critics forward and one backward (4 Fc).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

warnings.filterwarnings("ignore")
ROOT = Path(__file__).resolve().parents[1]


def mlp_flops(sizes: list[int], rows: int) -> float:
    return 2.0 * rows * sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))


def matmul_gflops(n: int = 1024, reps: int = 10) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t) / 1e9


def main(overrides: list[str]) -> None:
    from formation.config import as_config, register_configs
    from formation.trainer import Trainer, _BUFFER_KEYS

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = as_config(compose("config", overrides=["logger=none", "run.progress=false", *overrides]))
    trainer = Trainer(cfg, tempfile.mkdtemp())
    n, algo, env = trainer.n_agents, cfg.algo, trainer.env.base_env
    rows = trainer.batch_env_steps * n
    obs = env.obs_dim
    critic_in = obs + 2 if algo.critic.value == "local" else n * (obs + 2)
    fa = mlp_flops([obs, *cfg.model.actor_cells, 2], rows)
    fc = mlp_flops([critic_in, *cfg.model.critic_cells, 1], rows)
    flops_per_update = 8 * fc + fa + (3 * fa + 4 * fc) / algo.policy_delay

    it = iter(trainer.collector)
    for _ in range(5):
        batch = next(it)
        trainer.buffer.extend(batch.select(*_BUFFER_KEYS).reshape(-1))
    collect, updates, ceiling = [], [], []
    for _ in range(5):
        ceiling.append(matmul_gflops())
        t = time.perf_counter()
        batch = next(it)
        collect.append(batch.numel() / (time.perf_counter() - t))
        trainer.buffer.extend(batch.select(*_BUFFER_KEYS).reshape(-1))
        t = time.perf_counter()
        for _ in range(50):
            trainer.update(trainer.buffer.sample())
        updates.append(50 / (time.perf_counter() - t))
    trainer.collector.shutdown()
    ups, gf = statistics.median(updates), statistics.median(ceiling)
    achieved = ups * flops_per_update / 1e9
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; {cfg.formation.name}-{n}, "
          f"{env.batch_size[0]} envs, batch {rows} agent rows, actor {cfg.model.actor_cells}, critic {cfg.model.critic_cells} ({algo.critic.value})")
    print("| measure | median of 5 |\n|---|---:|")
    print(f"| collection (actor in the loop, exploration noise) | {statistics.median(collect):,.0f} frames/s |")
    print(f"| TD3 updates (TD3Loss, policy_delay {algo.policy_delay}) | {ups:,.1f} updates/s |")
    print(f"| FLOPs per update | {flops_per_update / 1e6:,.2f} MFLOP |")
    print(f"| achieved in updates | {achieved:,.1f} GFLOP/s |")
    print(f"| fp32 matmul 1024^3 (same run) | {gf:,.1f} GFLOP/s |")
    print(f"| fraction of the matmul rate | {100 * achieved / gf:.1f} % |")


if __name__ == "__main__":
    main(sys.argv[1:])
