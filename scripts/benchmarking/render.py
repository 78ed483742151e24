"""``reports/benchmarks.md`` from the benchmark's summary (what ``benchmark.json`` holds)."""

from __future__ import annotations

from benchmarking.repro import SAMPLE_EVERY_S
from benchmarking.update import BREAKDOWN_N, BREAKDOWN_PHASES, BREAKDOWN_UPDATES, FORWARD_PARTS


def render(summary: dict) -> str:
    repro, micro, host = summary["repro"], summary["throughput"], summary["machine"]
    gpu = f", {host['gpu']}" if "gpu" in host else ""
    stages = repro["stages"]
    lines = [
        "# Benchmarks",
        "",
        f"Measured by `python scripts/benchmark.py` on {host['cpu_cores']} CPU cores "
        f"({host.get('cpu_model', host['cpu'])}, bf16 {'native' if host.get('cpu_bf16_native') else 'not native'}"
        f"{_isa(host)}{gpu}), "
        f"{host['memory_gib']} GiB, Python {host['python']}, {summary['date']}: one `dvc repro` of "
        f"{'the targets ' + ', '.join(summary['targets']) if summary['targets'] else 'the whole DAG'} "
        f"on `{summary['params']}`, in a fresh clone with an empty DVC cache (every stage ran).",
        "",
        f"- **dvc repro wall-clock: {summary['dvc_repro_wall_s']:.1f} s** "
        f"({summary['dvc_repro_wall_s'] / 60:.1f} min), {len(stages)} stages",
        f"- CPU time of the whole process tree: {repro['cpu_s']:.1f} s; "
        f"mean busy cores {summary['mean_busy_cores']:.2f} of {host['cpu_cores']}",
        f"- peak resident memory of the tree (dvc included): {repro['peak_rss_mib']:.0f} MiB",
        *_bars(summary),
        *_breakdown_lines(summary),
        "## Throughput (timed loops of the real functions, in the clone)",
        "",
        "| measurement | value |",
        "|---|---:|",
        *[f"| {name} | {_number(micro[name])} |" for name in sorted(micro)],
        "",
        "## Stages",
        "",
        "Wall-clock from DVC's `Running stage` line to its `Updating lock file` line (start-up of",
        "`python -m`, loading, training, evaluation and writing included); steps/s = the stage's",
        "training steps (env steps for `expert`) over that wall-clock. Peak memory: the stage's",
        f"processes, sampled every {SAMPLE_EVERY_S} s. Outside training and evaluation: the wall-clock less",
        "the stage's map of seed jobs (`dtla.training.parallel.map_jobs`, as the stage's process timed it):",
        "imports, loading, writing and DVC's bookkeeping; blank for a stage without seed jobs.",
        "",
        "| stage | wall-clock (s) | outside training and evaluation (s) | CPU (s) | peak memory (MiB) | training steps | steps/s |",
        "|---|---:|---:|---:|---:|---:|---:|",
        *[f"| `{s['name']}` | {s['wall_s']:.1f} | {_optional(s.get('outside_jobs_s'))} | {s['cpu_s']:.1f} | "
          f"{s['peak_rss_mib']:.0f} | {'' if s['training_steps'] is None else s['training_steps']} | "
          f"{'' if s['steps_per_s'] is None else format(s['steps_per_s'], ',.1f')} |" for s in stages],
        f"| **sum of stages** | {sum(s['wall_s'] for s in stages):.1f} | {_optional(_outside_sum(stages))} | "
        f"{sum(s['cpu_s'] for s in stages):.1f} | max {max((s['peak_rss_mib'] for s in stages), default=0):.0f} | | |",
        "",
    ]
    return "\n".join(lines)


def _bars(summary: dict) -> list[str]:
    lines = []
    if summary.get("prompt_dtla_update_core_ms") is not None:
        lines.append(f"- `prompt_dtla@{BREAKDOWN_N}`: {summary['prompt_dtla_update_core_ms']:.1f} core-ms per update "
                     f"(wall-clock x cores / updates, evaluation included), "
                     f"{summary['prompt_dtla_update_cpu_ms']:.1f} CPU-ms")
    if summary.get("sweep"):
        sweep = summary["sweep"]
        lines.append(f"- the README's sweep point, `dvc exp run -S {sweep['params']}` after the full run (same clone "
                     f"and cache): **{sweep['wall_s']:.1f} s** ({sweep['wall_s'] / 60:.1f} min), "
                     f"{len(sweep['stages_run'])} stages: {', '.join(f'`{n}`' for n in sweep['stages_run'])}")
    if summary.get("quick_look"):
        look = summary["quick_look"]
        lines.append(f"- its quick look on the base replicates, `{look['command']}` from the full run (its cache, "
                     f"the sweep point's run-cache entries removed): **{look['wall_s']:.1f} s** "
                     f"({look['wall_s'] / 60:.1f} min), {len(look['stages_run'])} stages")
    return lines + [""]


def _breakdown_lines(summary: dict) -> list[str]:
    breakdowns = summary.get("update_breakdown_ms") or {}
    if not breakdowns:
        return []
    # The same table from the run's summary or from benchmark.json (whose keys are sorted): the
    # code before first, the phases in the order of an update, then the forward's parts.
    labels = sorted(breakdowns, key=lambda label: not label.startswith("before"))
    phases = [p for p in (*BREAKDOWN_PHASES, *(f"forward: {part}" for part in FORWARD_PARTS))
              if any(p in b for b in breakdowns.values())]
    lines = [
        f"## Where a Prompt-DTLA update goes (N = {BREAKDOWN_N:,}, batch 128, one thread, ms)",
        "",
        f"Mean over {BREAKDOWN_UPDATES} updates of the real training functions on the same data (seed 0's LAM "
        "latents), each code version on its own params.yaml; the forward's parts from `record_function` "
        "labels in the model (profiled separately, scaled to the forward's time; the old code has none).",
        "",
        "| phase | " + " | ".join(labels) + " |",
        "|---|" + "---:|" * len(labels),
    ]
    for phase in [*phases, "total"]:
        cells = [f"{breakdowns[label][phase]:.2f}" if phase in breakdowns[label] else "" for label in labels]
        name = f"**{phase}**" if phase == "total" else phase
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    evaluation = summary.get("evaluation_breakdown_s") or {}
    if evaluation:
        lines += ["", "Evaluation of the final N = 1,000 model (seed 0, one thread, key-value cache): "
                  + "; ".join(f"{k} {v:.2f}" for k, v in evaluation.items()) + "."]
    return lines + [""]


def _isa(host: dict) -> str:
    """``; ISA avx2 avx512f`` from the machine record's flags (a record from before them: nothing)."""
    flags = [name for name, present in (host.get("isa_flags") or {}).items() if present]
    return f"; ISA {' '.join(flags) or 'none of avx2, avx512f, avx512_bf16, amx'}" if "isa_flags" in host else ""


def _optional(value: float | None) -> str:
    return "" if value is None else f"{value:.1f}"


def _outside_sum(stages: list[dict]) -> float | None:
    """The time outside training and evaluation over the stages that have seed jobs."""
    outside = [s["outside_jobs_s"] for s in stages if s.get("outside_jobs_s") is not None]
    return sum(outside) if outside else None


def _number(value: float) -> str:
    return f"{value:,.0f}" if value >= 100 else f"{value:.3g}"



def rounded(value):
    """Floats to 4 significant decimals, for a readable committed JSON."""
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, dict):
        return {key: rounded(item) for key, item in value.items()}
    if isinstance(value, list):
        return [rounded(item) for item in value]
    return value
