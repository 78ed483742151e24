"""dtla: a reproduction of Prompt-DTLA (In-Context Generalization to New Tasks From Unlabeled Observation Data).

Importing the package registers ``dtla/GoToDoorRandom-v0`` and ``dtla/GoToDoorNew-v0`` with gymnasium.
"""

from dtla.envs import register_envs

register_envs()
