"""What a config says of the task: its formation, and the keys that fix the meaning of an observation."""

from __future__ import annotations

from formation.config.schema import ConfigError
from formation.task.shapes import Formation, make_formation
from formation.task.teams import MIXED, TeamPool

__all__ = ["TASK_KEYS", "ANY_TEAM_KEYS", "make_formation_from_config"]

# Config keys that fix the meaning of an agent's observation: a checkpoint runs only where they agree.
TASK_KEYS = (
    "formation.name",
    "formation.n_agents",
    "env.observation",
    "env.observed_neighbours",
    "env.observed_velocities",
    "env.obstacles.observed",
    "env.goal_clip",
    "env.neighbour_radius",
    "env.agent_frame",
    "env.scenario",
    "env.scenario_kwargs",
)
# ... of which these alone with ``env.observation: slot``, whose observation does not depend on the team
# (the observed slot does depend on how slots are oriented)
ANY_TEAM_KEYS = (
    "env.observation",
    "env.observed_neighbours",
    "env.observed_velocities",
    "env.obstacles.observed",
    "env.goal_clip",
    "env.neighbour_radius",
    "env.agent_frame",
    "reward.slot_frame",
    "env.scenario",
    "env.scenario_kwargs",
)


def _number_rows(value, key: str, width: int | None = None) -> list[list[float]] | None:
    """``formation.points`` / ``formation.a_fm``: a list of lists of numbers (ints welcome), as floats, each row
    ``width`` long (``None``: as many as there are rows)."""
    if value is None:
        return None
    ok = isinstance(value, (list, tuple)) and all(isinstance(row, (list, tuple)) for row in value)
    if not ok or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for row in value for x in row):
        raise ConfigError(f"{key} = {value!r} must be a list of lists of numbers, e.g. [[0, 0], [2, 0]]")
    width = len(value) if width is None else width
    ragged = [i for i, row in enumerate(value) if len(row) != width]
    if ragged:
        raise ConfigError(f"{key} = {value!r}: row {ragged[0]} has {len(value[ragged[0]])} numbers, every row needs {width}")
    return [[float(x) for x in row] for row in value]


def make_formation_from_config(config) -> Formation | TeamPool:
    """The ``Formation`` that ``config.formation`` (a typed ``Config``) describes, or the ``TeamPool``
    of ``formation.name: mixed``."""
    f = config.formation
    if f.name == MIXED:
        return TeamPool(f, config.env.d_safe)
    return make_formation(
        f.name,
        f.n_agents,
        f.spacing,
        points=_number_rows(f.points, "formation.points", width=2),
        a_fm=_number_rows(f.a_fm, "formation.a_fm"),
        a_gfm=f.a_gfm,
        d_safe=config.env.d_safe,
    )
