"""BenchMARL (TorchRL's benchmarking library) on this project's model, behind the ``benchmarl`` extra.

``task``: the task family ``marl_mec`` (a BenchMARL ``TaskClass`` over TorchRL's ``PettingZooWrapper`` of the
parallel env, groups ``uav`` and ``user``, the global state for centralised critics; named tasks in
``configs/benchmarl/``). ``learner``: a BenchMARL algorithm trained into a run directory of this project's shape
(``benchmarl-mappo``, ``benchmarl-masac``, ... in the learner registry), evaluated by this project's evaluator on
the shared evaluation seeds. Nothing here is imported unless a BenchMARL learner or task is used.
"""

from marl_mec.config import ConfigError

INSTALL = "pip install -e '.[benchmarl]'"


def require_benchmarl() -> None:
    """Import BenchMARL (and its TorchRL), or a ``ConfigError`` saying how to install the extra (exit 2)."""
    try:
        import benchmarl  # noqa: F401
        import torchrl  # noqa: F401
    except ImportError as exc:
        raise ConfigError(
            f"the BenchMARL learners and tasks need the benchmarl extra ({exc}); install it with: {INSTALL}"
        ) from None
