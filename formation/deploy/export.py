"""The trained actor for onboard use: one agent's observation in, its velocity command out.

    python -m formation.deploy.export outputs/<run>                    # last.pt -> <run>/export/actor.pt2 and actor.onnx
    python -m formation.deploy.export <checkpoint.pt> --out DIR --latency

The paper runs the actor on each robot (a Jetson Nano or a Raspberry Pi): decentralized
execution needs only the shared actor and the agent's own observation. ``onboard_actor`` rebuilds
it from a checkpoint as a plain ``nn.Sequential`` (the ``MultiAgentMLP`` layers and
``TanhModule``'s scaling, no TensorDict, no agent dimension): ``(B, obs_dim)`` -> ``(B, 2)``,
``v_max * tanh(mlp(o))`` for the symmetric bounds [-v_max, v_max] of the paper. It is exported with
``torch.export`` (``.pt2``, loadable by ``torch.export.load`` / AOTInductor) and, when ``onnx`` and
``onnxscript`` are installed, to ONNX for onnxruntime; ``--latency`` times one decision of one
agent on one CPU thread (median and p99) for the eager, exported and ONNX actors.

With ``env.agent_frame=slot`` (the default) the policy observes and commands in the agent's own axes (x from the
goal towards its slot, ``formation.task.agent_axes``); the exported graph holds the rotation, so that a robot
feeds it what it senses in its world frame: inputs ``observation`` ``(B, obs_dim)`` in world axes and
``slot_offset`` ``(B, 2)`` (its slot minus the goal, in the world's axes), output ``action`` ``(B, 2)``: its velocity in
world axes. The observation's layout is in ``docs/export.md``; ``tests/test_export.py`` checks the graph against the env.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import torch
from torch import nn

from formation.algorithms.networks import _linear_names, load_policy, make_actor
from formation.cli.entry import load_config
from formation.config.schema import AgentFrame
from formation.envs.native import make_env
from formation.runs.checkpoint import CheckpointError, find_checkpoint, load_checkpoint

__all__ = ["onboard_actor", "export_actor", "decision_latency", "InWorldAxes", "example_inputs"]


class _ScaledTanh(nn.Module):
    """``TanhModule`` for symmetric bounds: ``v_max * tanh(x)``."""

    def __init__(self, v_max: float) -> None:
        super().__init__()
        self.v_max = v_max

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.v_max * torch.tanh(x)


class InWorldAxes(nn.Module):
    """An own-axes actor (``env.agent_frame=slot``) that takes and gives world-frame vectors: ``(observation (B, D),
    slot_offset (B, 2))`` -> ``(B, 2)``. Each 2-vector of the observation (to the goal, to its slot, to each observed
    neighbour, each neighbour's velocity and each obstacle) is turned into the agent's axes, the actor decides there,
    and its command is turned back, as the env does (``formation.task.frames``). The turn is a fixed placement matrix
    and two products, so ``torch.export`` and ONNX take it without a scatter."""

    def __init__(self, actor: nn.Module, obs_dim: int, neighbours: int, obstacles: int, velocities: bool = False) -> None:
        super().__init__()
        self.actor = actor
        speeds = neighbours if velocities else 0  # the observation's layout: formation.task.observers
        starts = [
            0,
            2,
            *(4 + 2 * j for j in range(neighbours)),
            *(4 + 3 * neighbours + 2 * j for j in range(speeds)),
            *(4 + 3 * neighbours + 2 * speeds + 3 * j for j in range(obstacles)),
        ]
        xs = torch.tensor(starts)
        place_x, place_y = torch.zeros(len(starts), obs_dim), torch.zeros(len(starts), obs_dim)
        place_x[torch.arange(len(starts)), xs] = 1.0
        place_y[torch.arange(len(starts)), xs + 1] = 1.0
        keep = torch.ones(obs_dim)
        keep[xs], keep[xs + 1] = 0.0, 0.0
        self.register_buffer("place_x", place_x)  # (P, D): where the x of each vector sits
        self.register_buffer("place_y", place_y)
        self.register_buffer("keep", keep)  # (D,): the entries that are no vectors (flags, radii)

    def forward(self, observation: torch.Tensor, slot_offset: torch.Tensor) -> torch.Tensor:
        norm = torch.linalg.vector_norm(slot_offset, dim=-1, keepdim=True)
        world_x = torch.zeros_like(slot_offset) + torch.tensor([1.0, 0.0])
        u = torch.where(norm > 1e-6, slot_offset / norm.clamp_min(1e-12), world_x)  # agent_axes
        ux, uy = u[:, :1], u[:, 1:]
        x, y = observation @ self.place_x.T, observation @ self.place_y.T  # (B, P)
        turned = (ux * x + uy * y) @ self.place_x + (ux * y - uy * x) @ self.place_y  # to_agent_frame
        a = self.actor(observation * self.keep + turned)
        return torch.cat([ux * a[:, :1] - uy * a[:, 1:], uy * a[:, :1] + ux * a[:, 1:]], dim=-1)  # from_agent_frame


def onboard_actor(state: dict) -> tuple[nn.Module, int]:
    """The actor of a checkpoint ``state`` as a plain module ``(B, obs_dim)`` -> ``(B, 2)``, and obs_dim; an own-axes
    policy as :class:`InWorldAxes`, ``(B, obs_dim), (B, 2)`` -> ``(B, 2)``, all in world axes."""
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
        layers += [linear, nn.ReLU()]
    layers[-1] = _ScaledTanh(env.config.v_max)  # the head: no activation after the last layer, tanh scaling instead
    module = nn.Sequential(*layers)
    if AgentFrame(config.env.agent_frame) is AgentFrame.slot:
        e = config.env
        module = InWorldAxes(module, env.obs_dim, e.observed_neighbours, e.obstacles.observed, e.observed_velocities)
    return module.eval(), env.obs_dim


def example_inputs(module: nn.Module, obs_dim: int, batch: int = 2) -> tuple[torch.Tensor, ...]:
    """Zeros of the shapes ``module`` takes: ``(observation,)`` or, in own axes, ``(observation, slot_offset)``."""
    observation = torch.zeros(batch, obs_dim)
    return (observation, torch.zeros(batch, 2)) if isinstance(module, InWorldAxes) else (observation,)


def export_actor(checkpoint: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """Write ``actor.pt2`` (torch.export) and, if ONNX export is available, ``actor.onnx``; batch dim dynamic."""
    state = load_checkpoint(checkpoint)
    module, obs_dim = onboard_actor(state)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    example = example_inputs(module, obs_dim)  # a batch of 2, not 1: torch.export specializes a size-1 dimension
    batch = torch.export.Dim("batch", min=1, max=4096)
    shapes = tuple({0: batch} for _ in example)
    program = torch.export.export(module, example, dynamic_shapes=shapes)
    written = {"pt2": out / "actor.pt2"}
    torch.export.save(program, written["pt2"])
    try:
        import onnx  # noqa: F401  (torch's exporter needs onnx and onnxscript)
        import onnxscript  # noqa: F401
    except ImportError:
        return written
    written["onnx"] = out / "actor.onnx"
    names = ["observation", "slot_offset"][: len(example)]
    with warnings.catch_warnings():  # both inputs share the batch dimension, which the exporter names once: as meant
        warnings.filterwarnings("ignore", message="# The axis name: batch will not be used")
        torch.onnx.export(
            module,
            example,
            str(written["onnx"]),
            input_names=names,
            output_names=["action"],
            dynamic_shapes=shapes,
            dynamo=True,
            external_data=False,
            verbose=False,
        )
    return written


def decision_latency(fn, inputs: tuple[torch.Tensor, ...], repeats: int = 2000) -> tuple[float, float]:
    """Median and p99 in microseconds of ``fn(*inputs)``, one agent's inputs (``example_inputs(..., batch=1)``)."""
    inputs = tuple(torch.randn_like(x) for x in inputs)
    for _ in range(50):
        fn(*inputs)
    times = []
    for _ in range(repeats):
        start = time.perf_counter_ns()
        fn(*inputs)
        times.append((time.perf_counter_ns() - start) / 1000)
    times.sort()
    return statistics.median(times), times[int(0.99 * len(times)) - 1]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m formation.deploy.export", description=__doc__.splitlines()[0])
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
        inputs = example_inputs(module, obs_dim, batch=1)
        names = ["observation", "slot_offset"][: len(inputs)]
        rows = {"eager (torch)": lambda *x: module(*x), "torch.export": torch.export.load(written["pt2"]).module()}
        if "onnx" in written:
            import onnxruntime as ort

            options = ort.SessionOptions()
            options.intra_op_num_threads = options.inter_op_num_threads = 1
            session = ort.InferenceSession(str(written["onnx"]), options, providers=["CPUExecutionProvider"])
            rows["onnxruntime"] = lambda *x: session.run(None, {name: t.numpy() for name, t in zip(names, x)})
        print(f"one agent's decision, 1 thread, obs_dim {obs_dim}:")
        print("| runtime | median (µs) | p99 (µs) |\n|---|---:|---:|")
        with torch.no_grad():
            for name, fn in rows.items():
                median, p99 = decision_latency(fn, inputs)
                print(f"| {name} | {median:.1f} | {p99:.1f} |")


if __name__ == "__main__":
    main()
