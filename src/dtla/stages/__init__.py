"""One module per DVC stage; each ``main()`` is its stage's ``cmd`` (``python -m dtla.stages.<name>``)."""

from __future__ import annotations

import functools
import sys
from typing import Callable

from dtla.config import ParamsError
from dtla.data.trajectories import DataError


def run_stage(main: Callable[[], None]) -> Callable[[], None]:
    """Turn a bad param or a bad input file into one clear line on stderr and exit code 2.

    Stages validate the whole ``params.yaml`` and their inputs before any work, so such an
    error leaves every existing output untouched.
    """

    @functools.wraps(main)
    def wrapper() -> None:
        try:
            main()
        except (ParamsError, DataError) as error:
            print(f"error: {error}", file=sys.stderr)
            sys.exit(2)

    return wrapper
