"""Studies: batches of runs (resumable, never deleting; local workers or Ray Tune), the comparisons, the paper's
figures and headline, and the study files under ``configs/studies/`` they read."""
