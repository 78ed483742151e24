"""Stage ``validate_params``: the gate every other stage depends on.

It tracks the whole ``params.yaml`` and validates it. DVC runs it first, so a bad value
anywhere, or an unknown key in any section (``dvc exp run -S +typo=1``), stops ``dvc repro``
here, before DVC deletes the outputs of any stage that would rerun. Its output is a constant
stamp: a valid change of params leaves the stamp's hash as it was, so downstream stages rerun
only for the params they list themselves.
"""

from __future__ import annotations

from dtla.atomic import write_text
from dtla.config import Paths, load_params
from dtla.stages import run_stage


@run_stage
def main() -> None:
    load_params()
    write_text(Paths.params_stamp, "params.yaml is valid\n")
    print(f"validate_params: params.yaml is valid; wrote {Paths.params_stamp}")


if __name__ == "__main__":
    main()
