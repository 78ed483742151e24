"""Where a stage's jobs run (``dtla.training.parallel``): forked processes on a CPU, spawned ones
where the jobs use CUDA, or submitit jobs (SLURM, or its local executor here), all giving the
results of one process running the jobs in order."""

from __future__ import annotations

import hashlib
import shutil
import sys

import cloudpickle
import pytest
import torch

from conftest import deep_update, make_dvc_repo, real_interpreter_env, run
from dtla.config import ParamsError
from dtla.training import outputs as out
from dtla.training import parallel
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline, copy_repo, file_hashes, output_hashes

# A stage's jobs are defined in its ``__main__``, which cloudpickle sends by value; the jobs here
# are this test module's, which the cluster's job process could not import by name.
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def noisy_sum(seed: int, scale: torch.Tensor) -> tuple[float, int]:
    torch.manual_seed(seed)
    return float((torch.randn(8) * scale).sum()), torch.get_num_threads()


def closure_jobs():
    """A stage's kind of job: a closure over data the parent loaded (spawn must pickle it)."""
    scale = torch.tensor([3.0])

    def job(seed: int) -> tuple[float, int]:
        return noisy_sum(seed, scale)

    return job, [noisy_sum(seed, scale)[0] for seed in (0, 1, 2)]


def job_folders(folder) -> int:
    """The submitit jobs that ran with ``folder`` as their folder (one named by its job id each)."""
    return sum(path.name.isdigit() for path in folder.iterdir())


def test_cuda_jobs_start_spawned_and_cpu_jobs_forked():
    assert parallel.start_method("cuda") == "spawn" and parallel.start_method("cpu") == "fork"


def test_spawned_workers_give_the_in_order_results_with_one_thread_each():
    job, expected = closure_jobs()
    # device="cuda" only picks the start method: these jobs never touch a GPU, so this runs anywhere.
    results = parallel.map_jobs(job, [0, 1, 2], 3, device="cuda")
    assert [value for value, _ in results] == expected
    assert [threads for _, threads in results] == [1, 1, 1]


def test_submitit_s_local_executor_runs_the_jobs_and_names_the_one_that_failed(tmp_path, monkeypatch):
    monkeypatch.setenv("DTLA_PARALLEL", "submitit")
    monkeypatch.setenv("DTLA_SUBMITIT_CLUSTER", "local")
    monkeypatch.setenv("DTLA_SUBMITIT_FOLDER", str(tmp_path / "jobs"))
    scale = torch.tensor([3.0])
    ran = tmp_path / "ran"
    ran.mkdir()

    def fails_on_seed_1(seed: int) -> float:
        (ran / str(seed)).write_text(str(torch.get_num_threads()))  # the shared file system, as on a cluster
        if seed == 1:
            raise ValueError("no data for seed 1")
        return noisy_sum(seed, scale)[0]

    # Seed 0's job succeeds, seed 1's fails: the map waits for both and names only seed 1's.
    with pytest.raises(parallel.JobsFailed, match=r"^1 of 2 jobs failed: job 1 \(submitit .*\): ValueError: no data for seed 1$"):
        parallel.map_jobs(fails_on_seed_1, [0, 1], "auto")
    assert {path.name: path.read_text() for path in ran.iterdir()} == {"0": "1", "1": "1"}  # one thread each
    assert job_folders(tmp_path / "jobs") == 2  # a log folder per job, where the message points


def out_hashes(root, outs) -> dict[str, str]:
    """md5 of every file of ``outs`` (files or folders) under ``root``."""
    hashes = {}
    for name in outs:
        path = root / name
        hashes.update(file_hashes(root, name) if path.is_dir() else {name: hashlib.md5(path.read_bytes()).hexdigest()})
    return hashes


@pytest.mark.slow
def test_a_stage_run_on_submitit_writes_the_outputs_of_its_local_run(tmp_path_factory, tmp_path):
    """The tiny pipeline's ``decoder@2`` once more, its seed a submitit job (the local executor):
    it waits for the job and writes the same bytes as the local run did."""
    built = built_pipeline(tmp_path_factory)
    root = copy_repo(built, tmp_path / "repo")
    outs = list(output_hashes(root, {"decoder@2"}))
    for name in outs:
        shutil.rmtree(root / name) if (root / name).is_dir() else (root / name).unlink()
    env = {**real_interpreter_env(), "PYTHONPATH": str(root / "src"), "DTLA_PARALLEL": "submitit",
           "DTLA_SUBMITIT_CLUSTER": "local", "DTLA_SUBMITIT_FOLDER": str(tmp_path / "jobs")}
    # dvc.yaml's command: both seed lists, seed 0 and the claims' seed 3, a submitit job each.
    run([sys.executable, "-m", "dtla.stages.decoder", "--n-labelled", "2", "--replicates", "all"], root, env=env)
    assert job_folders(tmp_path / "jobs") == 2
    assert out_hashes(root, outs) == out_hashes(built, outs)


@pytest.mark.parametrize("variable, value, allowed", [
    ("DTLA_PARALLEL", "ray", "allowed: local, submitit"),
    ("DTLA_SUBMITIT_CLUSTER", "pbs", "allowed: slurm, local"),
    ("DTLA_SUBMITIT_PARAMETERS", "partition=cpu", "is not JSON"),
    ("DTLA_SUBMITIT_PARAMETERS", "[1]", "allowed: a JSON object"),
])
def test_a_bad_backend_setting_is_refused_naming_the_variable(variable, value, allowed):
    with pytest.raises(ParamsError, match=rf"^{variable} = .*{allowed}"):
        parallel.backend_from_environment({variable: value})


def test_the_backend_settings_are_read_from_the_environment():
    backend = parallel.backend_from_environment({
        "DTLA_PARALLEL": "submitit", "DTLA_SUBMITIT_CLUSTER": "slurm", "DTLA_SUBMITIT_FOLDER": "/shared/jobs",
        "DTLA_SUBMITIT_PARAMETERS": '{"slurm_partition": "cpu", "timeout_min": 30}'})
    assert backend == parallel.Backend("submitit", "slurm", parallel.Path("/shared/jobs"),
                                       {"slurm_partition": "cpu", "timeout_min": 30})
    assert parallel.backend_from_environment({}) == parallel.Backend()


@pytest.mark.cuda
@pytest.mark.slow
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_tiny_pipeline_trains_two_seeds_side_by_side_on_cuda(tmp_path):
    params = deep_update(PIPELINE_PARAMS, {
        "device": "cuda", "seeds": [0, 1],
        **{section: {"num_workers": 2} for section in ("expert", "lam", "labelled", "policies")}})
    root = make_dvc_repo(tmp_path / "repo", params)
    env = {**real_interpreter_env(), "PYTHONPATH": str(root / "src")}
    run(["dvc", "repro"], root, env=env)
    for seed in (0, 1):  # every seed's expert and LAM, trained side by side on the GPU
        assert (root / out.expert_model(seed)).is_file() and (root / out.lam_model(seed)).is_file()
    assert (root / "reports" / "tables.md").is_file()
