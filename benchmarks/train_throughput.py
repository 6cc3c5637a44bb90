"""Collection FPS and TD3 gradient updates/s at the default sizes, against the CPU's matmul rate.

    .venv/bin/python benchmarks/train_throughput.py [overrides ...]      # e.g. formation=diamond
    .venv/bin/python benchmarks/train_throughput.py --grid               # batch x width table

Builds the default training setup (conf/config.yaml plus the given Hydra overrides), then measures
in one run, interleaved: a 1024^3 fp32 matmul (the machine's ceiling), collection with the actor
in the loop, and `TD3.update` (the batched update of `formation/algorithms/td3_update.py`, equal to
TorchRL's TD3Loss: clipped double-Q, delayed actor). FLOPs per update are counted from the layer sizes:
critic step = online twin forward + backward (3 x 2 Fc) plus target actor and twin target critics (Fa + 2 Fc); actor step (every policy_delay) = actor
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


def measure(overrides: list[str], repeats: int = 5, updates_per_repeat: int = 50) -> dict:
    """Collection frames/s, updates/s, FLOPs per update and the same-run matmul rate (medians)."""
    from formation.cli.store import as_config, register_configs
    from formation.training.trainer import Trainer

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = as_config(compose("config", overrides=["logger=none", "run.progress=false", *overrides]))
    trainer = Trainer(cfg, tempfile.mkdtemp())
    td3 = trainer.algorithm
    n, algo, env = trainer.n_agents, cfg.algo, trainer.env.base_env
    rows = td3.batch_env_steps * n
    obs = env.obs_dim
    critic_in = obs + 2  # the local critic Q(o_i, a_i)
    fa = mlp_flops([obs, *cfg.model.actor_cells, 2], rows)
    fc = mlp_flops([critic_in, *cfg.model.critic_cells, 1], rows)
    flops_per_update = 8 * fc + fa + (3 * fa + 4 * fc) / algo.policy_delay

    it = iter(trainer.collector)
    while len(td3.buffer) < td3.batch_env_steps:
        td3.store(next(it))
    collect, updates, ceiling = [], [], []
    for _ in range(repeats):
        ceiling.append(matmul_gflops())
        t = time.perf_counter()
        batch = next(it)
        collect.append(batch.numel() / (time.perf_counter() - t))
        td3.store(batch)
        td3.update(td3.buffer.sample())  # warm
        t = time.perf_counter()
        for _ in range(updates_per_repeat):
            td3.update(td3.buffer.sample())
        updates.append(updates_per_repeat / (time.perf_counter() - t))
    trainer.collector.shutdown()
    ups = statistics.median(updates)
    return dict(
        cfg=cfg,
        n=n,
        envs=env.batch_size[0],
        rows=rows,
        collect=statistics.median(collect),
        updates=ups,
        flops=flops_per_update,
        achieved=ups * flops_per_update / 1e9,
        ceiling=statistics.median(ceiling),
    )


def main(overrides: list[str]) -> None:
    m = measure(overrides)
    cfg, algo = m["cfg"], m["cfg"].algo
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; {cfg.formation.name}-{m['n']}, "
        f"{m['envs']} envs, batch {m['rows']} agent rows, actor {cfg.model.actor_cells}, critic {cfg.model.critic_cells}"
    )
    print("| measure | median of 5 |\n|---|---:|")
    print(f"| collection (actor in the loop, exploration noise) | {m['collect']:,.0f} frames/s |")
    print(f"| TD3 updates (TD3.update, policy_delay {algo.policy_delay}) | {m['updates']:,.1f} updates/s |")
    print(f"| FLOPs per update | {m['flops'] / 1e6:,.2f} MFLOP |")
    print(f"| achieved in updates | {m['achieved']:,.1f} GFLOP/s |")
    print(f"| fp32 matmul 1024^3 (same run) | {m['ceiling']:,.1f} GFLOP/s |")
    print(f"| fraction of the matmul rate | {100 * m['achieved'] / m['ceiling']:.1f} % |")


def grid(overrides: list[str]) -> None:
    """Updates/s and the fraction of the matmul rate against batch rows and network width (bf16 autocast was
    measured here too and removed: docs/notes/removed-switches.md)."""
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    print("| batch (agent rows) | cells | updates/s | agent rows/s | GFLOP/s | of matmul rate |")
    print("|---:|---:|---:|---:|---:|---:|")
    for cells in (128, 256):
        for batch in (256, 1024, 4096, 16384):
            net = f"[{cells},{cells}]"
            m = measure(
                [*overrides, f"algo.batch_size={batch}", f"model.actor_cells={net}", f"model.critic_cells={net}"],
                repeats=3,
                updates_per_repeat=max(5, 20_000 // batch),
            )
            print(
                f"| {m['rows']} | {cells} | {m['updates']:,.1f} | {m['updates'] * m['rows']:,.0f} "
                f"| {m['achieved']:,.1f} | {100 * m['achieved'] / m['ceiling']:.0f} % |",
                flush=True,
            )


if __name__ == "__main__":
    args = sys.argv[1:]
    if "--grid" in args:
        grid([a for a in args if a != "--grid"])
    else:
        main(args)
