"""dtla: a reproduction of Prompt-DTLA (In-Context Generalization to New Tasks From Unlabeled Observation Data).

Importing the package registers ``dtla/GoToDoorRandom-v0`` and ``dtla/GoToDoorNew-v0`` with gymnasium.
``dtla.load_policy(...)`` loads any trained policy of the grid (:mod:`dtla.api`); it is imported on
first use, so that ``import dtla`` stays light (no torch).
"""

from dtla.envs import register_envs

register_envs()

_API = ("load_policy", "Policy", "PromptError", "trained_policies", "evaluation_prompts")


def __getattr__(name: str):
    if name in _API:
        from dtla import api

        return getattr(api, name)
    raise AttributeError(f"module 'dtla' has no attribute {name!r}")


__all__ = ["register_envs", *_API]
