"""The YAML files mirror the typed schema key for key; the schema's defaults are what ``python train.py`` runs, and
the paper's files set exactly ``formation.config.paper``'s values on top of them."""

import dataclasses
from pathlib import Path

import pytest
import yaml

from formation.algorithms import ALGORITHMS
from formation.config.schema import Config, EnvConfig, EvalConfig, FormationConfig, LoggerConfig, ModelConfig, RewardConfig, RunConfig, to_dict

CONF = Path(__file__).resolve().parents[1] / "conf"

# group -> (schema of every file in it, the file that holds the schema's defaults)
GROUPS = {
    "formation": (FormationConfig, "v"),
    "env": (EnvConfig, "default"),  # the recipe; env=paper sets the paper's task on top
    "reward": (RewardConfig, "hold_slot"),
    "model": (ModelConfig, "mlp"),
    "logger": (LoggerConfig, "csv"),
}


ALGORITHM_BASE_FILES = {"td3": "td3_fast"}  # an algorithm schema's base file where it is not algo/<name>.yaml
# the file of the paper's values in each group that has them (formation.config.paper.PAPER), over the group's base
PAPER_FILES = {"env": "paper", "reward": "paper", "algo": "td3"}


def _keys(node, prefix=""):
    """Dotted keys of a nested dict, down to the leaves (a dict-valued field such as env.scenario_kwargs is a leaf)."""
    out = {}
    for key, value in node.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value and key != "scenario_kwargs":
            out.update(_keys(value, name + "."))
        else:
            out[name] = value
    return out


def _schema_keys(schema) -> dict:
    return _keys(to_dict(_instance(schema)) if schema is Config else dataclasses.asdict(_instance(schema)))


def _instance(schema):
    return schema()


def resolved(group: str, name: str) -> dict:
    """The keys and values a file of ``group`` sets, with those of the files of its group it starts from."""
    raw = yaml.safe_load((CONF / group / f"{name}.yaml").read_text())
    values = {}
    for parent in raw.pop("defaults", []):
        if isinstance(parent, str) and parent not in ("_self_",) and not parent.startswith("/"):
            values.update(resolved(group, parent))
    values.update(_keys(raw))
    return values


def _plain(value):
    return value.value if hasattr(value, "value") else value


def _files(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.mark.parametrize("group, name", [(g, n) for g in [*GROUPS, "algo"] for n in _files(g)])
def test_every_yaml_of_a_group_mirrors_its_schema_key_for_key(group, name):
    values = resolved(group, name)
    schema = ALGORITHMS[values["name"]].config_class if group == "algo" else GROUPS[group][0]
    expected = set(_keys({f.name: _default(f) for f in dataclasses.fields(schema)}))
    assert set(values) == expected, f"conf/{group}/{name}.yaml: missing {sorted(expected - set(values))}, unknown {sorted(set(values) - expected)}"


def _default(field):
    value = field.default_factory() if field.default_factory is not dataclasses.MISSING else field.default
    return dataclasses.asdict(value) if dataclasses.is_dataclass(value) else _plain(value)


@pytest.mark.parametrize(
    "group, schema, name",
    [
        *((g, s, n) for g, (s, n) in GROUPS.items()),
        *(("algo", s, ALGORITHM_BASE_FILES.get(s.name, s.name)) for s in sorted({c.config_class for c in ALGORITHMS.values()}, key=lambda s: s.name)),
    ],
)
def test_the_base_file_of_each_group_holds_the_schema_defaults(group, schema, name):
    defaults = _keys({f.name: _default(f) for f in dataclasses.fields(schema)})
    assert resolved(group, name) == {k: _plain(v) for k, v in defaults.items()}


def test_python_train_py_runs_the_schema_defaults():
    from formation.cli.entry import compose_config
    from formation.cli.store import default_config

    assert to_dict(compose_config()) == to_dict(default_config())
    assert compose_config() == Config(algo=ALGORITHMS["td3"].config_class())  # the dataclasses' own defaults


@pytest.mark.parametrize("group", PAPER_FILES)
def test_the_paper_files_set_exactly_the_paper_values_over_the_defaults(group):
    from formation.config.paper import PAPER

    base = resolved(group, GROUPS[group][1] if group in GROUPS else ALGORITHM_BASE_FILES["td3"])
    paper = resolved(group, PAPER_FILES[group])
    assert {k: v for k, v in paper.items() if base[k] != v} == PAPER[group]


def test_the_paper_task_in_python_is_the_paper_files():
    from formation.cli.entry import compose_config
    from formation.config.paper import paper_env, paper_reward

    paper, built = to_dict(compose_config(["env=paper", "reward=paper", "algo=td3"])), to_dict(Config(env=paper_env(), reward=paper_reward()))
    assert built["env"] == paper["env"]
    assert built["reward"] == paper["reward"]
    assert paper_env(num_envs=3).observation.value == "paper" and paper_env(num_envs=3).num_envs == 3


def test_a_checkpoint_that_lacks_a_key_loads_it_at_the_paper_value(tmp_path):
    """A checkpoint of before a key existed ran at the key's paper value, not at the default the schema has now."""
    import torch

    from formation.cli.store import as_config, default_config
    from formation.runs.checkpoint import load_checkpoint, save_checkpoint

    saved = to_dict(default_config())
    for group, key in (("env", "agent_frame"), ("env", "goal_clip"), ("reward", "c_near"), ("algo", "deploy")):
        del saved[group][key]
    save_checkpoint({"config": saved, "actor": {"w": torch.zeros(1)}}, tmp_path / "old.pt")
    config = as_config(load_checkpoint(tmp_path / "old.pt")["config"])
    assert (config.env.agent_frame.value, config.env.goal_clip, config.reward.c_near, config.algo.deploy.value) == ("world", 0.0, 0.0, "online")
    assert config.env.observation.value == "slot"  # a key it holds keeps its value


def test_a_checkpoint_with_a_moved_key_loads_it_under_its_new_name_and_a_command_line_is_told_it(tmp_path):
    import torch

    from formation.cli.store import MOVED_KEYS, as_config, check_command_line, default_config
    from formation.runs.checkpoint import load_checkpoint, save_checkpoint

    saved = to_dict(default_config())
    del saved["env"]["d_safe"], saved["env"]["d_wp"]
    saved["reward"].update(d_safe=0.8, d_wp=0.4)  # where 0.4 kept them
    save_checkpoint({"config": saved, "actor": {"w": torch.zeros(1)}}, tmp_path / "old.pt")
    config = as_config(load_checkpoint(tmp_path / "old.pt")["config"])
    assert (config.env.d_safe, config.env.d_wp) == (0.8, 0.4)
    assert as_config(saved).env.d_safe == 0.8  # a saved dict typed directly moves them too
    assert set(MOVED_KEYS) == {"reward.d_safe", "reward.d_wp"}
    with pytest.raises(SystemExit, match=r"^error: reward.d_safe is now env.d_safe \(it moved after commit \w+\): env.d_safe=0.8$"):
        check_command_line(["formation=x", "reward.d_safe=0.8"])


@pytest.mark.parametrize("file, section, schema", [("config", "run", RunConfig), ("evaluate", "eval", EvalConfig)])
def test_the_root_files_hold_the_loop_and_evaluation_defaults(file, section, schema):
    raw = yaml.safe_load((CONF / f"{file}.yaml").read_text())
    defaults = {f.name: _default(f) for f in dataclasses.fields(schema)}
    assert raw[section] == defaults
    if file == "config":
        assert {k: raw[k] for k in ("seed", "device", "resume")} == {
            k: _default(f) for f in dataclasses.fields(Config) for k in [f.name] if k in ("seed", "device", "resume")
        }


def test_a_checkpoint_of_before_the_clean_up_loads_unless_it_used_a_removed_switch():
    from formation.cli.store import REMOVED_KEYS, as_config, default_config
    from formation.config.schema import ConfigError

    saved = to_dict(default_config())
    saved["reward"].update(margin=0.0, slot_bonus_narrow_at=0.8)  # as every checkpoint of 7ff5df1 holds them
    saved["algo"].update(bf16=False, deploy_polyak=0.9995)
    assert as_config(saved) == default_config()
    saved["reward"]["margin"] = 0.25
    with pytest.raises(ConfigError, match=rf"reward.margin = 0.25: this switch was removed after commit {REMOVED_KEYS['reward.margin'].commit}"):
        as_config(saved)


@pytest.mark.parametrize(
    "group, key, value",
    [
        ("model", "activation", "tanh"),
        ("model", "critic_norm", True),
        ("algo", "critic", "centralized"),
        ("algo", "loss_function", "l1"),
        ("algo", "max_grad_norm", 1.0),
        ("env", "start_grid", 4),
        ("formation", "edges", [[0, 1]]),
        ("env", "observation", "relative"),
    ],
)
def test_a_checkpoint_of_0_4_loads_unless_it_used_a_switch_of_the_second_prune(group, key, value):
    """Issue 46's prune: a 0.4 TD3 checkpoint holds these keys at their neutral values and loads; one that set another
    value stops with the key and the commit to run. MAPPO keeps algo.critic and algo.max_grad_norm."""
    from formation.cli.store import REMOVED_KEYS, as_config, default_config
    from formation.config.removed import REMOVED_VALUES
    from formation.config.schema import ConfigError

    saved = to_dict(default_config())
    saved["model"].update(activation="relu", critic_norm=False)  # as every 0.4 checkpoint holds them
    saved["algo"].update(critic="local", loss_function="l2", max_grad_norm=None)
    saved["env"]["start_grid"], saved["formation"]["edges"] = 0, None
    assert as_config(saved) == default_config()
    saved[group][key] = value
    dotted = f"{group}.{key}"
    commit = REMOVED_KEYS[dotted].commit if dotted in REMOVED_KEYS else REMOVED_VALUES[dotted, value]
    with pytest.raises(ConfigError, match=rf"^{group}.{key} = .*: this switch was removed after commit {commit}"):
        as_config(saved)
    mappo = to_dict(default_config("mappo"))
    assert as_config({**mappo, "algo": {**mappo["algo"], "critic": "local", "name": "ippo"}}).algo.critic.value == "local"


def test_the_generated_reference_names_every_key_with_its_comment():
    from formation.reference.config import markdown

    page = markdown()
    rows = [line for line in page.splitlines() if line.startswith("| `")]
    documented = {line.split("`")[1] for line in rows}
    assert set(_keys(to_dict(Config()))) - {k for k in _keys(to_dict(Config())) if k.startswith("algo.")} <= documented
    assert {f"algo.{f.name}" for f in dataclasses.fields(ALGORITHMS["td3"].config_class)} <= documented
    assert not [line for line in rows if line.rstrip().endswith("|  |")], "a key without a comment"


def test_the_reference_keeps_whole_comments_and_placeholders_when_rendered():
    """A ``|`` in a comment ends no cell (also in rows with enum choices), and ``<k>`` is shown, not taken for a tag."""
    import markdown as md

    from formation.reference.config import markdown

    html = md.markdown(markdown(), extensions=["tables"])
    backend = html[html.index("<code>env.backend</code>") :].split("</tr>")[0]
    assert backend.count("</td>") == 4 and "| vmas: the same task under VMAS physics" in backend
    assert "seed_&lt;k&gt;/" in html
