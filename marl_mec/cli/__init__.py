"""The ``marl-mec`` command line: thin verbs that parse, load the config and call the library (``main``: the
parser; ``verbs``: training, evaluation, plots and the batches; ``bench``: the benchmarks)."""

from marl_mec.cli.main import UsageError, main

__all__ = ["UsageError", "main"]
