"""The trained actor for onboard use: one agent's observation in, its velocity command out.

    python -m formation.export outputs/<run>                    # last.pt -> <run>/export/actor.pt2 and actor.onnx
    python -m formation.export <checkpoint.pt> --out DIR --latency

The paper runs the actor on each robot (a Jetson Nano or a Raspberry Pi): decentralized
execution needs only the shared actor and the agent's own observation. ``onboard_actor`` rebuilds
it from a checkpoint as a plain ``nn.Sequential`` (the ``MultiAgentMLP`` layers and
``TanhModule``'s scaling, no TensorDict, no agent dimension): ``(B, obs_dim)`` -> ``(B, 2)``,
``v_max * tanh(mlp(o))`` for the symmetric bounds [-v_max, v_max] of the paper. It is exported with
``torch.export`` (``.pt2``, loadable by ``torch.export.load`` / AOTInductor) and, when ``onnx`` and
``onnxscript`` are installed, to ONNX for onnxruntime; ``--latency`` times one decision of one
agent on one CPU thread (median and p99) for the eager, exported and ONNX actors.

With ``env.agent_frame=slot`` the observation and the command are in the agent's own axes (x from the goal
towards its slot, ``formation.task.agent_axes``): the robot turns its sensed vectors with
``formation.task.to_agent_frame`` and its command back with ``from_agent_frame``, as the env does.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch
from torch import nn

from formation.checkpoint import CheckpointError, find_checkpoint, load_checkpoint
from formation.cli import load_config
from formation.env import make_env
from formation.models import ACTIVATIONS, _linear_names, load_policy, make_actor

__all__ = ["onboard_actor", "export_actor", "decision_latency"]


class _ScaledTanh(nn.Module):
    """``TanhModule`` for symmetric bounds: ``v_max * tanh(x)``."""

    def __init__(self, v_max: float) -> None:
        super().__init__()
        self.v_max = v_max

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.v_max * torch.tanh(x)


def onboard_actor(state: dict) -> tuple[nn.Module, int]:
    """The actor of a checkpoint ``state`` as a plain module ``(B, obs_dim)`` -> ``(B, 2)``, and obs_dim."""
    config = load_config(state["config"])
    if config.run.seeds > 1:
        raise CheckpointError("this checkpoint holds stacked seeds; export one member's (seed_<k>/checkpoints/last.pt)")
    env = make_env(config, num_envs=1)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model)
    load_policy(actor, state["actor"])
    mlp = actor[0].module
    layers: list[nn.Module] = []
    sizes = [env.obs_dim, *config.model.actor_cells, 2]
    for i, name in enumerate(_linear_names(mlp)):
        linear = nn.Linear(sizes[i], sizes[i + 1])
        linear.weight.data.copy_(mlp.params[name]["weight"].data)
        linear.bias.data.copy_(mlp.params[name]["bias"].data)
        layers += [linear, ACTIVATIONS[config.model.activation]()]
    layers[-1] = _ScaledTanh(env.config.v_max)  # the head: no activation after the last layer, tanh scaling instead
    return nn.Sequential(*layers).eval(), env.obs_dim


def export_actor(checkpoint: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """Write ``actor.pt2`` (torch.export) and, if ONNX export is available, ``actor.onnx``; batch dim dynamic."""
    state = load_checkpoint(checkpoint)
    module, obs_dim = onboard_actor(state)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    example = torch.zeros(2, obs_dim)  # not 1: torch.export specializes a size-1 dimension
    batch = torch.export.Dim("batch", min=1, max=4096)
    program = torch.export.export(module, (example,), dynamic_shapes=({0: batch},))
    written = {"pt2": out / "actor.pt2"}
    torch.export.save(program, written["pt2"])
    try:
        import onnx  # noqa: F401  (torch's exporter needs onnx and onnxscript)
        import onnxscript  # noqa: F401
    except ImportError:
        return written
    written["onnx"] = out / "actor.onnx"
    torch.onnx.export(module, (example,), str(written["onnx"]), input_names=["observation"], output_names=["action"],
                      dynamic_shapes=({0: batch},), dynamo=True, external_data=False, verbose=False)
    return written


def decision_latency(fn, obs_dim: int, repeats: int = 2000) -> tuple[float, float]:
    """Median and p99 in microseconds of ``fn(observation)`` for one agent, ``(1, obs_dim)``."""
    x = torch.randn(1, obs_dim)
    for _ in range(50):
        fn(x)
    times = []
    for _ in range(repeats):
        start = time.perf_counter_ns()
        fn(x)
        times.append((time.perf_counter_ns() - start) / 1000)
    times.sort()
    return statistics.median(times), times[int(0.99 * len(times)) - 1]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m formation.export", description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="a checkpoint file, or a run directory (its last.pt)")
    parser.add_argument("--out", help="output folder (default: <run>/export)")
    parser.add_argument("--latency", action="store_true", help="time one agent's decision on one thread")
    args = parser.parse_args(argv)
    try:
        path = find_checkpoint(args.checkpoint, prefer=("last.pt", "best.pt"))
        out = Path(args.out) if args.out else path.parent.parent / "export"
        written = export_actor(path, out)
    except (CheckpointError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
    for kind, file in written.items():
        print(f"{kind}: {file}")
    if args.latency:
        torch.set_num_threads(1)
        module, obs_dim = onboard_actor(load_checkpoint(path))
        rows = {"eager (torch)": lambda x: module(x), "torch.export": torch.export.load(written["pt2"]).module()}
        if "onnx" in written:
            import onnxruntime as ort

            options = ort.SessionOptions()
            options.intra_op_num_threads = options.inter_op_num_threads = 1
            session = ort.InferenceSession(str(written["onnx"]), options, providers=["CPUExecutionProvider"])
            rows["onnxruntime"] = lambda x: session.run(None, {"observation": x.numpy()})
        print(f"one agent's decision, 1 thread, obs_dim {obs_dim}:")
        print("| runtime | median (µs) | p99 (µs) |\n|---|---:|---:|")
        with torch.no_grad():
            for name, fn in rows.items():
                median, p99 = decision_latency(fn, obs_dim)
                print(f"| {name} | {median:.1f} | {p99:.1f} |")


if __name__ == "__main__":
    main()
