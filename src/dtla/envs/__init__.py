"""The GoToDoor environments, their tasks and the optimal oracle (no torch on this floor)."""

from dtla.envs.colours import register_extra_colours
from dtla.envs.gotodoor import ACTION_NAMES, N_ACTIONS, GoToDoorEnv
from dtla.envs.tasks import ENV_NAMES, Task, all_tasks, new_eval_tasks, split_tasks

ENV_IDS = {"GoToDoorRandom": "dtla/GoToDoorRandom-v0", "GoToDoorNew": "dtla/GoToDoorNew-v0"}


def register_envs() -> None:
    """Register both ids with gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for name, variant in (("GoToDoorRandom", "random"), ("GoToDoorNew", "new")):
        if ENV_IDS[name] not in registry:
            register(
                id=ENV_IDS[name],
                entry_point="dtla.envs.gotodoor:GoToDoorEnv",
                kwargs={"variant": variant},
                max_episode_steps=None,
            )


__all__ = [
    "ACTION_NAMES",
    "ENV_IDS",
    "ENV_NAMES",
    "N_ACTIONS",
    "GoToDoorEnv",
    "Task",
    "all_tasks",
    "new_eval_tasks",
    "register_envs",
    "register_extra_colours",
    "split_tasks",
]
