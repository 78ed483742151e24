"""The benchmark's measurements, one module each (``scripts/benchmark.py`` runs them in order):

- :mod:`benchmarking.repro`: one ``dvc repro`` timed stage by stage (wall-clock, CPU, peak memory,
  training steps, and the time outside each stage's training and evaluation);
- :mod:`benchmarking.sweep`: the README's sweep point after it, and its comparison commands;
- :mod:`benchmarking.throughput`: timed loops of the real training functions;
- :mod:`benchmarking.update`: where one Prompt-DTLA update goes, phase by phase, and an evaluation's time;
- :mod:`benchmarking.machine`: the machine's record (cores, CPU model, the ISA flags that tell CPUs apart);
- :mod:`benchmarking.projection`: the wall-clock on more cores, projected from a measured run;
- :mod:`benchmarking.render`: ``reports/benchmarks.md`` from the summary.
"""
