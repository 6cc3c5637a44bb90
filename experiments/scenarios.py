"""Every named scenario the experiments evaluate policies on, and the suites that group them: a row's overrides are
written once, here (``model_card.py``, ``generalist_table.py``, ``generalist_scaling.py`` and ``scale_suite.py`` read
them; ``tests/test_policies.py`` replays the card's).

A scenario is a label and the ``evaluate.py`` overrides that make it; a suite is a list of labels. Every row takes the
time limit from its team (``env.max_steps: null``); a card's ``card.json`` keeps the overrides its rows were measured with.
"""

from __future__ import annotations

ARROW = "formation=custom formation.n_agents=null formation.points=[[0,0],[-2,2],[-2,-2],[-4,4],[-4,-4],[-4,0],[-6,0]]"
HEXAGON = "formation=custom formation.n_agents=null formation.points=[[0,0],[2,0],[1,1.732],[-1,1.732],[-2,0],[-1,-1.732],[1,-1.732]]"
SQUARE_RING = "formation=custom formation.n_agents=null formation.points=[[-2,-2],[0,-2],[2,-2],[2,0],[2,2],[0,2],[-2,2],[-2,0]]"
TEN_OF_FIFTY = "[0,5,10,15,20,25,30,35,40,45]"


def _team(shape: str, n: int, extra: str = "") -> str:
    return f"formation={shape} formation.n_agents={n}" + (f" {extra}" if extra else "")


#: label -> the overrides that make the scenario
SCENARIOS: dict[str, str] = {
    **{f"{s}-{n}": _team(s, n) for s, n in (("v", 3), ("x", 5), ("line", 6), ("v", 7), ("circle", 8), ("grid", 9), ("diamond", 10), ("circle", 12))},
    # the card's unseen sizes
    **{f"{s}-{n}": _team(s, n) for s, n in (("v", 15), ("grid", 16), ("circle", 20), ("grid", 25), ("circle", 30), ("circle", 50), ("circle", 100))},
    "hexagon-7": HEXAGON,
    "square-ring-8": SQUARE_RING,
    "arrow-7 (shape held out)": ARROW,
    "Fig. 7: diamond-10, agents 8, 9 non-cooperative": _team("diamond", 10, "eval.noncooperative=[8,9]"),
    "diamond-10, agent 0 stops at step 20": _team("diamond", 10, "env.failed_agents=[0] env.fail_step=20"),
    "diamond-10, agents 0 and 5 stop at step 20": _team("diamond", 10, "env.failed_agents=[0,5] env.fail_step=20"),
    "diamond-10, agent 3 fails at step 20": _team("diamond", 10, "env.failed_agents=[3] env.fail_step=20"),
    "diamond-10, agents 3, 7 fail at step 20": _team("diamond", 10, "env.failed_agents=[3,7] env.fail_step=20"),
    "diamond-10, observation noise 0.1": _team("diamond", 10, "env.obs_noise=0.1"),
    "diamond-10, 3 obstacles it does not see": _team("diamond", 10, "env.obstacles.count=3"),
    # sizes held out of the 3-12 mixture, the time limit from the team
    "circle-15 (N held out)": _team("circle", 15),
    "grid-20 (N held out)": _team("grid", 20),
    "circle-50 (N held out)": _team("circle", 50),
    # crowds (with the card's grid-25 and circle-100), intruders inside the formation, failures (the scale bars)
    **{f"{s}-{n}": _team(s, n) for s, n in (("line", 20), ("line", 30), ("grid", 36), ("grid", 49), ("circle", 200), ("random", 20), ("random", 50))},
    "grid-9, agent 0 non-cooperative": _team("grid", 9, "env.noncooperative=[0]"),
    "grid-25, agents 0, 1 non-cooperative": _team("grid", 25, "env.noncooperative=[0,1]"),
    "x-9, agent 0 non-cooperative": _team("x", 9, "env.noncooperative=[0]"),
    "v-15, agents 0, 5, 10 stop at step 20": _team("v", 15, "env.failed_agents=[0,5,10] env.fail_step=20"),
    "circle-50, 10 agents stop at step 20": _team("circle", 50, f"env.failed_agents={TEN_OF_FIFTY} env.fail_step=20"),
    # the validation suite: disjoint from the card and the bars, fixed before the run it chooses a seed from
    **{f"{s}-{n}": _team(s, n) for s, n in (("line", 24), ("grid", 30), ("circle", 75), ("random", 35))},
    "x-13, agent 3 non-cooperative": _team("x", 13, "env.noncooperative=[3]"),
    "diamond-16, agents 2, 9 stop at step 30": _team("diamond", 16, "env.failed_agents=[2,9] env.fail_step=30"),
    # a thousand agents: the pairwise maths compiled
    **{f"{s}-1000": _team(s, 1000, "env.compile=true") for s in ("grid", "random", "circle")},
}

#: the model card's rows: (group, label)
CARD = [
    *(("trained", team) for team in ("v-3", "x-5", "line-6", "v-7", "circle-8", "grid-9", "diamond-10", "circle-12")),
    *(("unseen size", team) for team in ("v-15", "grid-16", "circle-20", "grid-25", "circle-30", "circle-50")),
    ("unseen shape", "hexagon-7"),
    ("unseen shape", "square-ring-8"),
    ("scripted agents", "Fig. 7: diamond-10, agents 8, 9 non-cooperative"),
    ("failing agents", "diamond-10, agent 0 stops at step 20"),
    ("failing agents", "diamond-10, agents 0 and 5 stop at step 20"),
    ("noise", "diamond-10, observation noise 0.1"),
    ("100 agents", "circle-100"),
]
#: ``generalist_table.py --only`` key -> label
GENERALIST_TABLE = {
    "v3": "v-3",
    "x5": "x-5",
    "v7": "v-7",
    "diamond10": "diamond-10",
    "circle15": "circle-15 (N held out)",
    "grid20": "grid-20 (N held out)",
    "circle50": "circle-50 (N held out)",
    "arrow7": "arrow-7 (shape held out)",
    "fig7": "Fig. 7: diamond-10, agents 8, 9 non-cooperative",
    "fail1": "diamond-10, agent 3 fails at step 20",
    "fail2": "diamond-10, agents 3, 7 fail at step 20",
    "noise": "diamond-10, observation noise 0.1",
    "obstacles": "diamond-10, 3 obstacles it does not see",
}
#: ``scale_suite.py``'s suites: lists of labels
SCALE_SUITES = {
    "bars": [
        *("line-20", "line-30", "grid-25", "grid-36", "grid-49", "circle-100", "circle-200", "random-20", "random-50"),
        "grid-9, agent 0 non-cooperative",
        "grid-25, agents 0, 1 non-cooperative",
        "x-9, agent 0 non-cooperative",
        "v-15, agents 0, 5, 10 stop at step 20",
        "circle-50, 10 agents stop at step 20",
    ],
    "validation": [
        *("line-24", "grid-30", "circle-75", "random-35"),
        "x-13, agent 3 non-cooperative",
        "diamond-16, agents 2, 9 stop at step 30",
    ],
    "thousand": ["grid-1000", "random-1000", "circle-1000"],
}
