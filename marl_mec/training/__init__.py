"""Training: the off-policy loop (a solo run or a population), collectors, the recorder of run directories,
checkpoints and the env's saved state, and the entry points (``run``)."""
