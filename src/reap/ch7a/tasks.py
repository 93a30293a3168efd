"""The three robomimic tasks of Table 7.1 and how reap names them.

``registry`` is the task's key in robomimic's dataset registry (``robomimic.DATASET_REGISTRY``),
``env_name`` the robosuite environment its demonstrations were recorded in, ``horizon`` the
rollout horizon robomimic evaluates it with (400 steps at 20 Hz for all three), ``figure`` the
thesis figure that draws its slots (Figs 7.6-7.8).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Task:
    name: str
    env_name: str
    registry: str
    horizon: int
    figure: str


TASKS = {
    "lift": Task("lift", "Lift", "lift", 400, "fig_7_6"),
    "can": Task("can", "PickPlaceCan", "can", 400, "fig_7_7"),
    "square": Task("square", "NutAssemblySquare", "square", 400, "fig_7_8"),
}


def task(name: str) -> Task:
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown chapter-7a task {name!r} (one of {', '.join(TASKS)})") from None


SEQUENCE_FIGURE = "fig_7_9"  # one slot across an episode (of Square in the thesis)
