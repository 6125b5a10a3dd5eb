"""Benchmarks that print their figures: medians of interleaved repeats, measured in one process (the
processes x threads splits of ``bench_redq`` excepted, which time processes side by side on purpose).

``env``: the three env views; ``redq``: REDQ and MA-REDQ populations, per P, precision and thread count;
``parts``: where a step's time goes; ``learners``: the learners they time, at the paper's sizes; ``machine``: what
every result file records of the machine."""

from marl_mec.bench.env import bench_env
from marl_mec.bench.learners import EAGER_MODES, MODES
from marl_mec.bench.parts import PARTS, bench_parts
from marl_mec.bench.redq import bench_redq
from marl_mec.training.machine import machine

__all__ = ["EAGER_MODES", "MODES", "PARTS", "bench_env", "bench_parts", "bench_redq", "machine"]
