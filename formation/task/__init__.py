"""The formation task of the paper as pure, batched torch: one file per concern (``core`` composes them).

* ``episodes``: random starts (no two agents closer than d_safe), a random goal, obstacles, slots, roles;
* ``dynamics``: the action clipped to v_max, the non-cooperative script (section 5.3: straight to the
  goal at constant speed), failed and absent agents;
* ``measuring`` and ``rewarding``: errors, rings, formation, contacts; the reward (eq. 4-7 or the team
  variant, ``formation.task.reward``) and the end of episode;
* ``observers``: planar positions of the agents and the goal (section 4.1.1) and what came after;
* ``frames``: each agent's own axes; ``from_config``: the formation and task keys of a config.
"""

from formation.task.core import INFO_KEYS, FormationTask, Measurement, TaskView, validate_task_config
from formation.task.episodes import Episodes
from formation.task.frames import agent_axes, from_agent_frame, to_agent_frame
from formation.task.from_config import ANY_TEAM_KEYS, TASK_KEYS, make_formation_from_config
from formation.task.observers import observation_dim

__all__ = [
    "FormationTask",
    "TaskView",
    "Episodes",
    "Measurement",
    "INFO_KEYS",
    "TASK_KEYS",
    "ANY_TEAM_KEYS",
    "observation_dim",
    "validate_task_config",
    "make_formation_from_config",
    "agent_axes",
    "to_agent_frame",
    "from_agent_frame",
]
