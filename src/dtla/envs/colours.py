"""Orange and pink for minigrid, which has only six colours (XLand-MiniGrid has both).

Added in this one place, as colour indices 6 (orange) and 7 (pink) after minigrid's own
six, into the very dicts minigrid encodes and renders with, so ``grid.encode()`` and
``render()`` both know them. Minigrid's ``COLOR_NAMES`` (what its own envs sample from) is
left alone, so other minigrid environments are unchanged.
"""

from __future__ import annotations

import numpy as np
from minigrid.core import constants

EXTRA_COLOURS = {"orange": (6, (255, 140, 0)), "pink": (7, (255, 105, 180))}


def register_extra_colours() -> None:
    """Idempotently add orange (6) and pink (7) to minigrid's colour tables."""
    for name, (index, rgb) in EXTRA_COLOURS.items():
        existing = constants.COLOR_TO_IDX.get(name)
        if existing is not None and existing != index:
            raise RuntimeError(f"minigrid already maps colour {name!r} to {existing}, expected {index}")
        constants.COLORS[name] = np.array(rgb)
        constants.COLOR_TO_IDX[name] = index
        constants.IDX_TO_COLOR[index] = name


register_extra_colours()
