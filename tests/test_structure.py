"""The package's structure: no import circle, one algorithm seam, the same numbers as before the split."""

import ast
import json
from pathlib import Path

import pytest

from tests.test_train import TINY, compose_config

PACKAGE = Path(__file__).resolve().parents[1] / "formation"

# Mean critic loss per update phase of two tiny runs (V-3, and X-5 with slots and neighbours). First recorded
# before the task core and the algorithm seam were split out of env.py / trainer.py (Intel Xeon); re-recorded at
# 0.4.0 (AMD EPYC), whose one gather of a batch's minibatches draws the indices before the updates' smoothing noise
# instead of between them, and again when env.observation=relative, which they observed, was removed (AMD EPYC,
# docs/notes/removed-switches.md: seven short trainings of the presets gave bit-identical losses and actors before and
# after that prune). Few updates: other CPUs' rounding stays far inside the tolerance.
GOLDEN_LOSSES = json.loads(
    '{"local": [[120, 2.247970580123365], [160, 3.4257719058543445], [200, 3.886766529083252], [240, 3.2176431849598885]],'
    ' "slots_x5": [[120, 6.495816802978515], [160, 4.630625531077385], [200, 1.9724088102579116], [240, 3.1963946714997293]]}'
)
# The default reward was `team` when they were first recorded, the online actor was the one deployed (algo.deploy=target
# builds a copy of the actor at the start, whose initialisation draws from the seed's stream), and the default env the
# paper's task, without policy selection, two updates a step.
_THEN = ["algo.deploy=online", "env=paper", "run.select_episodes=0", "algo.updates_per_step=2.0"]
GOLDEN_OVERRIDES = {
    "local": ["reward=team", *_THEN],
    "slots_x5": ["formation=x", "formation.n_agents=5", "reward=team", "reward.c_slot=-1", "reward.c_near=-10", "env.observed_neighbours=2", *_THEN],
}


def _imports(path: Path) -> set[str]:
    """The ``formation.*`` modules a file imports, at any depth (function-level imports included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("formation"):
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.startswith("formation"))
    return names


def import_circle(package: Path) -> list[str] | None:
    """The first circle of module-level or function-level imports among ``package``'s modules, if any."""
    modules = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(package.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    graph = {m: {d for d in _imports(p) if d in modules and d != m} for m, p in modules.items()}
    state: dict[str, int] = {}

    def visit(m, path):
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return [*path, m, d]
            if d not in state and (circle := visit(d, [*path, m])):
                return circle
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (circle := visit(m, [])):
            return circle
    return None


def test_no_import_circle():
    assert import_circle(PACKAGE) is None


@pytest.mark.parametrize("name", sorted(GOLDEN_LOSSES))
def test_losses_are_those_of_before_the_split(tmp_path, name):
    from formation.training.trainer import Trainer

    trainer = Trainer(compose_config(TINY + ["logger=none", "run.total_frames=240", *GOLDEN_OVERRIDES[name]]), tmp_path)
    trainer.train()
    frames, losses = zip(*trainer.loss_history)
    golden_frames, golden_losses = zip(*GOLDEN_LOSSES[name])
    assert frames == golden_frames
    assert losses == pytest.approx(golden_losses, rel=1e-3)  # another CPU rounds otherwise; a change of behaviour moves them far more


def test_algorithms_are_chosen_by_name_from_one_registry():
    from formation.algorithms import ALGORITHMS, PPO, TD3
    from formation.algorithms.td3 import TD3Config
    from formation.cli.store import as_config
    from formation.config.schema import ConfigError

    config = compose_config(["algo=td3"])
    assert isinstance(config.algo, TD3Config) and ALGORITHMS[config.algo.name] is TD3 and TD3.config_class is TD3Config
    assert ALGORITHMS["ippo"] is ALGORITHMS["mappo"] is PPO
    with pytest.raises(ConfigError, match="algo.name = 'sac'; known: td3"):
        as_config({"algo": {"name": "sac"}})


#: the package's folders from the bottom up: a module imports from its own folder or from those below it only
LAYERS = ("config", "task", "envs", "algorithms", "runs", "cli", "deploy", "evaluation", "training", "reference")


def test_the_folders_are_layers_and_imports_point_down():
    """Every module lives in one of the layers' folders, and no module imports from a folder above its own
    (function-level imports included)."""
    loose = [p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py"]
    assert not loose, f"modules outside the layers' folders: {loose}"
    assert sorted(p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__") == sorted(LAYERS)
    upward = []
    for path in PACKAGE.rglob("*/*.py"):
        own = LAYERS.index(path.relative_to(PACKAGE).parts[0])
        for name in _imports(path):
            parts = name.split(".")
            if len(parts) > 1 and parts[1] in LAYERS and LAYERS.index(parts[1]) > own:
                upward.append(f"{path.relative_to(PACKAGE)} imports {name}")
    assert not upward, "\n".join(upward)


def test_the_training_loop_imports_only_the_rollout_and_the_metrics_of_evaluation():
    """Training plays episodes and scores them; the evaluation's pictures, report and command line stay out of it."""
    used = {name for path in (PACKAGE / "training").glob("*.py") for name in _imports(path) if name.startswith("formation.evaluation.")}
    assert {".".join(n.split(".")[:3]) for n in used} <= {"formation.evaluation.rollout", "formation.evaluation.metrics"}, used


def test_every_module_is_one_job_under_400_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py") if (n := len(p.read_text().splitlines())) >= 400}
    assert not long, f"split these by concern: {long}"


def test_no_layer_reaches_into_another():
    """The loop and its callbacks use other objects' public parts only: no private attribute (``x._y``) of an object
    they do not own."""
    import re

    for name in ("training/trainer.py", "training/callbacks.py", "training/selection.py"):
        source = (PACKAGE / name).read_text()
        reaching = [m for m in re.findall(r"\b(?!self\b)\w+\.(_[a-z]\w*)", source) if not m.startswith("__")]
        assert not reaching, f"{name} reaches into {reaching}"


def test_evaluation_and_training_need_no_hydra_app():
    """Hydra's app (``HydraConfig``, ``hydra.main``) stays in the entry points and ``cli``: the evaluation and the
    training loop take their command line and output folder as arguments, so Python calls them as the scripts do."""
    uses = [
        str(p.relative_to(PACKAGE))
        for folder in ("evaluation", "training", "deploy", "task", "envs", "algorithms")
        for p in (PACKAGE / folder).glob("*.py")
        if "HydraConfig" in p.read_text() or "hydra.main" in p.read_text()
    ]
    assert not uses, uses
