"""Checkpoints are atomic, tensor-only, and bad files give clear errors."""

import os

import pytest
import torch

from formation.cli.store import default_config
from formation.config.schema import to_dict
from formation.runs.checkpoint import CheckpointError, config_mismatches, find_checkpoint, load_checkpoint, save_checkpoint


def test_roundtrip_and_atomic_replace(tmp_path):
    path = tmp_path / "checkpoints" / "last.pt"
    save_checkpoint({"actor": {"w": torch.ones(2)}, "config": {"seed": 1}}, path)
    save_checkpoint({"actor": {"w": torch.zeros(2)}, "config": {"seed": 2}}, path)
    state = load_checkpoint(path)
    assert state["config"]["seed"] == 2 and state["actor"]["w"].sum() == 0
    assert os.listdir(path.parent) == ["last.pt"]  # no temporary file left behind


def test_failed_write_keeps_the_previous_checkpoint(tmp_path):
    path = tmp_path / "last.pt"
    save_checkpoint({"actor": {}, "config": {"seed": 1}}, path)

    class Boom:
        def __reduce__(self):
            raise RuntimeError("interrupted mid-write")

    with pytest.raises(RuntimeError, match="interrupted"):
        save_checkpoint({"actor": {}, "config": {}, "bad": Boom()}, path)
    assert load_checkpoint(path)["config"]["seed"] == 1
    assert os.listdir(tmp_path) == ["last.pt"]


def test_corrupt_missing_and_foreign_files(tmp_path):
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"definitely not a zip file")
    with pytest.raises(CheckpointError, match="corrupt.pt is truncated, corrupt"):
        load_checkpoint(bad)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.pt")
    notes = tmp_path / "notes.txt"
    notes.write_text("these are my notes\nnothing here\n")
    with pytest.raises(CheckpointError, match="notes.txt is truncated, corrupt or not a formation checkpoint"):
        load_checkpoint(notes)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.ones(1)}, other)
    with pytest.raises(CheckpointError, match="not a formation checkpoint"):
        load_checkpoint(other)


def test_pickled_code_is_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (os.system, ("echo pwned",))

    path = tmp_path / "evil.pt"
    torch.save({"actor": Evil(), "config": {}}, path)
    with pytest.raises(CheckpointError, match="holds objects other than tensors and plain values, refused") as err:
        load_checkpoint(path)
    assert "weights_only" not in str(err.value)  # torch's hint to turn the protection off is not repeated


def test_a_truncated_checkpoint_says_so(tmp_path):
    path = tmp_path / "last.pt"
    save_checkpoint({"actor": {"w": torch.ones(1000)}, "config": {"seed": 1}}, path)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="last.pt is truncated, corrupt or not a formation checkpoint"):
        load_checkpoint(path)


def test_find_checkpoint_prefers_best_then_last(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    save_checkpoint({"actor": {}, "config": {}}, tmp_path / "checkpoints" / "last.pt")
    assert find_checkpoint(tmp_path).name == "last.pt"
    save_checkpoint({"actor": {}, "config": {}}, tmp_path / "checkpoints" / "best.pt")
    assert find_checkpoint(tmp_path).name == "best.pt"
    with pytest.raises(CheckpointError, match="no checkpoint"):
        find_checkpoint(tmp_path / "checkpoints" / "..", prefer=("missing.pt",))


SCHEMA_DEFAULTS = to_dict(default_config())


def test_config_mismatches_name_the_keys():
    saved = {"formation": {"name": "v", "n_agents": 3}, "model": {"actor_cells": [128, 128]}, "seed": 0}
    current = {"formation": {"name": "v", "n_agents": 5}, "model": {"actor_cells": [128, 128]}, "seed": 1}
    diffs = config_mismatches(saved, current, ("formation", "model"), SCHEMA_DEFAULTS)
    assert diffs == ["formation.n_agents: 3 in the checkpoint, 5 requested"]


def test_a_key_newer_than_the_checkpoint_is_compared_at_the_value_it_ran_with():
    """As load_checkpoint fills it: at its paper value where the default is another (formation.config.paper), else
    at the schema's default."""
    from formation.config.paper import with_keys_it_lacks

    saved = with_keys_it_lacks({"env": {"observation": "paper"}})  # written before observed_neighbours and obstacles existed
    paper = {"observation": "paper", "observed_neighbours": 0, "obstacles": {"observed": 0}}
    keys = ("env.observation", "env.observed_neighbours", "env.obstacles")
    assert config_mismatches(saved, {"env": paper}, keys, SCHEMA_DEFAULTS) == []
    diffs = config_mismatches(saved, {"env": {**paper, "observed_neighbours": 4, "obstacles": {"observed": 2}}}, keys, SCHEMA_DEFAULTS)
    assert diffs == ["env.observed_neighbours: 0 in the checkpoint, 4 requested", "env.obstacles.observed: 0 in the checkpoint, 2 requested"]


def test_a_checkpoint_that_saved_a_removed_switch_loads_through_every_path(tmp_path):
    """0.3.0's runs (the shipped policy among them) saved run.minutes_per_agent: evaluate and resume read the
    checkpoint's config as a DictConfig, so load_checkpoint itself drops it."""
    from omegaconf import OmegaConf

    from formation.cli.store import as_config, default_config
    from formation.config.schema import to_dict

    config = to_dict(default_config())
    config["run"]["minutes_per_agent"] = 1.5
    path = save_checkpoint({"actor": {"w": torch.zeros(2)}, "config": config}, tmp_path / "old.pt")
    loaded = load_checkpoint(path)["config"]
    assert "minutes_per_agent" not in loaded["run"]
    assert as_config(OmegaConf.create(loaded)) == default_config()
