"""Evaluation on the shared seeds (deterministic episodes, summaries, the floors: uniform random and the
optimisation reference) and the statistics over training seeds (bootstrap intervals, IQM, orderings)."""
