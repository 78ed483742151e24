"""The wall-clock on more cores, projected from the committed benchmark's stage-by-stage record
(scripts/benchmarking/projection.py): hand-worked schedules, and the committed 2-core run."""

from __future__ import annotations

import json
import re
import sys

import pytest

from conftest import REPO_ROOT

sys.path.insert(0, str(REPO_ROOT / "scripts"))
from benchmarking import projection as pj  # noqa: E402

BENCHMARK = json.loads((REPO_ROOT / "reports" / "metrics" / "benchmark.json").read_text())
DOCUMENTS = ("docs/performance.md",)  # quotes the table under the marker (the README links to it)


@pytest.mark.parametrize("jobs, workers, cores, wall", [
    ([6.0, 6.0, 6.0], 3, 2, 9.0),  # three processes share two cores: each at 2/3 of a core
    ([1.0] * 7, 4, 2, 3.5),  # four at half a core (2 s), then three at 2/3 (1.5 s)
    ([2.0, 1.0, 1.0], 2, 2, 2.0),  # the third starts when the second ends, at 1 s
    ([3.0, 3.0], 2, 16, 3.0),  # idle cores do not speed a one-thread job
])
def test_jobs_share_the_cores_as_worked_by_hand(jobs, workers, cores, wall):
    assert pj.jobs_wall_s(jobs, workers, cores) == pytest.approx(wall)


def test_a_stage_is_its_serial_part_plus_its_jobs_on_auto_workers():
    stage = pj.StageWork("lam", 5.0, (10.0,) * 7, "python -m dtla.stages.lam")
    # auto on 2 cores: 4 processes, then 3 (dtla.training.parallel.resolve_workers): 20 + 15 s.
    assert pj.stage_wall_s(stage, 2) == pytest.approx(5.0 + 20.0 + 15.0)
    assert pj.stage_wall_s(stage, 8) == pytest.approx(5.0 + 10.0)  # all seven at once
    assert pj.project([stage, pj.StageWork("report", 3.0)], 8, outside_stages_s=1.0) == pytest.approx(19.0)


def test_a_claims_twin_joins_its_base_stage_and_budgets_scale_the_jobs():
    stages = [pj.StageWork("decoder@20", 5.0, (2.0,) * 3), pj.StageWork("decoder_claims@20", 5.0, (2.0,) * 7),
              pj.StageWork("decoder_claims@99", 5.0, (1.0,)), pj.StageWork("report", 4.0)]
    merged = pj.cells_of_ten(stages)
    assert [(s.name, len(s.jobs_cpu_s)) for s in merged] == [("decoder@20", 10), ("decoder_claims@99", 1), ("report", 0)]
    assert pj.with_width(stages[:1], 10)[0].jobs_cpu_s == (2.0,) * 10
    scaled = pj.at_budgets(stages[:1], lambda stage: 3.0)
    assert scaled[0].jobs_cpu_s == (6.0,) * 3 and scaled[0].serial_s == 5.0


def test_the_stage_work_splits_a_stage_s_cpu_over_its_seeds_less_the_serial_part():
    repro = {"stages": [
        {"name": "validate_params", "cmd": "python -m dtla.stages.validate_params", "wall_s": 5.0, "cpu_s": 1.0},
        {"name": "expert", "cmd": "python -m dtla.stages.expert", "wall_s": 50.0, "cpu_s": 91.0},
        {"name": "lam", "cmd": "python -m dtla.stages.lam", "wall_s": 30.0, "cpu_s": 40.0, "outside_jobs_s": 4.0},
    ]}
    work = pj.stage_work(repro, seeds_of=lambda cmd: 3, attempts_of=lambda name: [1, 2, 0] if name == "expert" else None)
    assert work[0] == pj.StageWork("validate_params", 5.0, (), repro["stages"][0]["cmd"])  # no seed jobs: as measured
    assert work[1].serial_s == 5.0 and work[1].jobs_cpu_s == pytest.approx((30.0, 60.0, 0.0))  # by PPO runs
    assert work[2].serial_s == 4.0 and work[2].jobs_cpu_s == pytest.approx((12.0,) * 3)  # recorded serial part


def test_the_projection_of_the_committed_run_on_its_two_cores_is_within_15_percent_of_it():
    measured = BENCHMARK["dvc_repro_wall_s"]
    cores = BENCHMARK["machine"]["cpu_cores"]
    projected = pj.committed_projection(REPO_ROOT, cores=(cores,))["params.yaml, stages as now"][cores]
    assert abs(projected - measured) <= 0.15 * measured, (projected, measured)


@pytest.mark.parametrize("document", DOCUMENTS)
def test_the_projection_table_quoted_is_the_code_s(document):
    table = "\n".join(pj.markdown(pj.committed_projection(REPO_ROOT)))
    text = (REPO_ROOT / document).read_text()
    block = re.search(r"<!-- from reports/metrics/benchmark.json \(projection\) -->\n(.*?)\n\n", text, re.S)
    assert block is not None and block.group(1) == table


def test_the_start_up_numbers_quoted_are_the_benchmark_s():
    text = (REPO_ROOT / "docs" / "performance.md").read_text()
    block = re.search(r"<!-- from reports/metrics/benchmark.json \(start-up\) -->\n(.*?)\n\n", text, re.S).group(1)
    repro = BENCHMARK["repro"]
    stages_cpu = sum(stage["cpu_s"] for stage in repro["stages"])
    own = repro["cpu_s"] - stages_cpu
    trivial = repro["stages"][0]
    words = " ".join(block.split())
    assert f"Of the committed benchmark's {repro['cpu_s']:.1f} CPU-s, the {len(repro['stages'])} stages' processes used " \
           f"{stages_cpu:.1f}; the other {own:.1f} ({own / len(repro['stages']):.1f} s a stage)" in words
    assert f"`{trivial['name']}`, took {trivial['wall_s']:.1f} s of wall-clock for {trivial['cpu_s']:.2f} s" in words
