"""Stage ``tasks_figure``: ``reports/figures/tasks.png``, both tasks as the paper's Figure 3 shows them."""

from __future__ import annotations

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dtla.config import Paths, load_params  # noqa: E402
from dtla.atomic import atomic_path  # noqa: E402
from dtla.envs import ENV_IDS  # noqa: E402
from dtla.stages import run_stage  # noqa: E402

FIGURE_SEED = 3


@run_stage
def main() -> None:
    load_params()  # validate the whole params file like every stage
    fig, axes = plt.subplots(1, 2, figsize=(8, 4.3))
    for ax, (name, env_id) in zip(axes, ENV_IDS.items()):
        env = gym.make(env_id, render_mode="rgb_array")
        _, info = env.reset(seed=FIGURE_SEED)
        ax.imshow(env.render())
        task = env.unwrapped.task
        ax.set_title(f"{name}\nball and target: {task.target_colour}")
        ax.axis("off")
        env.close()
    fig.tight_layout()
    path = Paths.figures / "tasks.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight", metadata={"Software": None})
    print(f"tasks_figure: wrote {path}")


if __name__ == "__main__":
    main()
