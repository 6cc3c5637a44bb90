"""The behaviour fingerprint: short trainings of the defaults and the presets, their critic losses, last evaluations
and deployed actors, to hold a change that should change nothing (a prune, a restructure) to that.

    .venv/bin/python experiments/fingerprint.py --out after.json                 # this checkout
    .venv/bin/python experiments/fingerprint.py --tree ../older --out before.json  # `formation` of another checkout
    .venv/bin/python experiments/fingerprint.py --compare before.json after.json  # SAME or DIFF per case

Each case trains 480 frames (a few dozen updates) of tiny networks on one thread; the actor is a hash of its
weights, so equal means bit-identical on this machine. ``--cases`` picks some of them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

HERE = Path(__file__).resolve()
#: small enough to train in seconds: the tests' TINY as it was when the fingerprint was first taken, copied, not
#: imported, so that a fingerprint taken later is comparable to an earlier one whatever the tests come to use
TINY = [
    "env.num_envs=8",
    "run.steps_per_batch=5",
    "algo.warmup_frames=80",
    "algo.batch_size=32",
    "run.eval_episodes=4",
    "run.eval_every_frames=200",
    "run.checkpoint_every_frames=200",
    "run.progress=false",
    "run.threads=1",
    "model.actor_cells=[32,32]",
    "model.critic_cells=[32,32]",
    "logger=none",
    "run.total_frames=480",
]
PPO_TINY = [o for o in TINY if not o.startswith("algo.")] + ["algo=mappo", "algo.rollout_steps=5", "algo.minibatch_size=48", "algo.epochs=2"]
CASES = {
    "default": TINY,
    "seeds2": [*TINY, "run.seeds=2"],
    "paper": [*TINY, "env=paper", "run.select_episodes=0"],
    "x5": [*TINY, "formation=x", "formation.n_agents=5"],
    "mappo": PPO_TINY,
    "vmas": [*TINY, "env=vmas"],
    "generalist": [*TINY, "experiment=generalist", "run.stop_success=0"],
}


def fingerprint(overrides: list[str]) -> dict:
    """One case, trained in this process with the ``formation`` on the path."""
    import torch
    from hydra import compose, initialize_config_dir
    from tensordict import TensorDict

    sys.path.insert(0, str(HERE.parents[1] / "benchmarks"))
    from layout import training_entry

    as_config, register_configs, Trainer, _ = training_entry()
    register_configs()
    conf = Path(__import__("formation").__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        config = as_config(compose("config", overrides=overrides))
    trainer = Trainer(config, tempfile.mkdtemp())
    result = trainer.train()
    weights = TensorDict.from_module(trainer.algorithm.actor).data
    digest = hashlib.sha1(b"".join(v.cpu().numpy().tobytes() for _, v in sorted(weights.items(True, True), key=lambda kv: str(kv[0]))))
    return {
        "losses": [round(float(x), 6) for _, x in trainer.loss_history],
        # the last evaluation's metrics (not the wall-clock minutes; NaN as a string, so that it equals itself)
        "evaluation": {k: repr(round(float(v), 6)) for k, v in result.items() if isinstance(v, (int, float)) and k != "minutes"},
        "actor": digest.hexdigest()[:16],
        "torch": torch.__version__,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the fingerprint here (default: print it)")
    parser.add_argument("--tree", type=Path, help="a checkout whose `formation` to fingerprint (default: this one)")
    parser.add_argument("--cases", nargs="+", choices=sorted(CASES), default=sorted(CASES))
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    parser.add_argument("--case", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.compare:
        before, after = (json.loads(p.read_text()) for p in args.compare)
        for name in sorted(set(before) | set(after)):
            print(f"{name}: {'SAME' if before.get(name) == after.get(name) else 'DIFF'}")
        return
    if args.case:  # one case, in a child process: its own RNG state and ConfigStore, `formation` from PYTHONPATH
        warnings.filterwarnings("ignore")
        print(json.dumps(fingerprint(CASES[args.case])))
        return
    env = dict(os.environ, PYTHONPATH=str((args.tree or HERE.parents[1]).resolve()))
    prints = {}
    for name in args.cases:
        child = subprocess.run([sys.executable, str(HERE), "--case", name], env=env, capture_output=True, text=True)
        if child.returncode:
            raise SystemExit(f"error: case {name} failed:\n{child.stderr[-2000:]}")
        prints[name] = json.loads(child.stdout.strip().splitlines()[-1])
        print(f"{name}: actor {prints[name]['actor']}, {len(prints[name]['losses'])} losses", flush=True)
    text = json.dumps(prints, indent=1)
    if args.out:
        args.out.write_text(text + "\n")
    else:
        print(text)


if __name__ == "__main__":
    main()
