"""``marl-mec export marl-eval``: run directories in marl-eval's JSON, read back with marl-eval's own loader and
checked against the nesting BenchMARL's own writer gives (each where it is installed)."""

import json

import numpy as np
import pytest

from marl_mec.cli import main
from marl_mec.config import load_config
from marl_mec.studies.export import marl_eval_data
from marl_mec.training.recorder import EVAL_FIELDS, Recorder


def fake_run(path, algo, seed, energies, extra=()):
    """A run directory as every learner leaves one (config.yaml, eval.csv), with evaluations every 2,000 steps."""
    cfg = load_config(None, [f"run.algo={algo}", f"run.seed={seed}", *extra])
    Recorder(cfg, path).close()
    lines = [",".join(EVAL_FIELDS)]
    for i, e in enumerate(energies):
        row = {"step": 2000 * (i + 1), "wall_s": 1.0, "cpu_s": 1.0, "return_mean": -10 * e, "return_ci95": 0.1}
        row |= {"energy_J_mean": e}
        row |= {"energy_J_ci95": 0.01, "deadline_violation_rate_mean": 0.01 * i, "outage_rate_mean": 0.0}
        row |= {"battery_violation_mean": 0.0}
        lines.append(",".join(str(row[k]) for k in EVAL_FIELDS))
    (path / "eval.csv").write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def runs(tmp_path):
    return [
        fake_run(tmp_path / "r0", "redq", 0, [12.0, 10.0]),
        fake_run(tmp_path / "r1", "redq", 1, [13.0, 9.5]),
        fake_run(tmp_path / "m0", "benchmarl-masac", 0, [20.0, 18.0]),
        fake_run(tmp_path / "m1", "benchmarl-masac", 1, [21.0, 17.0]),
    ]


def test_the_nesting_and_the_values(runs, tmp_path):
    data = marl_eval_data(runs)
    assert list(data) == ["marl_mec"] and list(data["marl_mec"]) == ["paper"]
    assert sorted(data["marl_mec"]["paper"]) == ["benchmarl-masac", "redq"]
    run = data["marl_mec"]["paper"]["redq"]["seed_1"]
    assert sorted(run) == ["absolute_metrics", "step_0", "step_1"]
    assert run["step_1"] == {
        "step_count": 4000,
        "return": [-95.0],
        "energy_J": [9.5],
        "deadline_violation_rate": [0.01],
        "outage_rate": [0.0],
    }
    assert run["absolute_metrics"]["energy_J"] == [9.5]  # the final evaluation's
    k9 = fake_run(tmp_path / "k9", "redq", 0, [5.0], ["scenario.num_users=9"])
    other = fake_run(tmp_path / "k5", "redq", 0, [5.0], ["scenario.num_users=5", "scenario.scheme=untreated"])
    assert sorted(marl_eval_data([k9, other])["marl_mec"]) == ["untreated_K5_M1", "users_9"]


def test_two_runs_of_one_task_algorithm_and_seed_are_refused(runs, tmp_path, capsys):
    again = fake_run(tmp_path / "again", "redq", 0, [11.0])
    assert main(["export", "marl-eval", str(runs[0]), str(again), "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert "algorithm redq, seed_0" in err and str(runs[0]) in err and not (tmp_path / "x.json").exists()


def test_the_cli_writes_what_marl_evals_loader_reads(runs, tmp_path):
    out = tmp_path / "eval.json"
    assert main(["export", "marl-eval", *map(str, runs), "--out", str(out)]) == 0
    raw = json.loads(out.read_text())
    assert raw == marl_eval_data(runs)
    pytest.importorskip("marl_eval")
    from marl_eval.utils.data_processing_utils import create_matrices_for_rliable, data_process_pipeline

    processed = data_process_pipeline(raw_data=raw, metrics_to_normalize=["return"])
    matrices, curves = create_matrices_for_rliable(
        data_dictionary=processed, environment_name="marl_mec", metrics_to_normalize=["return"]
    )
    # a (runs x tasks) matrix per metric and algorithm, holding each run's final evaluation
    np.testing.assert_allclose(np.sort(matrices["mean_energy_j"]["redq"].ravel()), [9.5, 10.0])
    np.testing.assert_allclose(np.sort(matrices["mean_energy_j"]["benchmarl-masac"].ravel()), [17.0, 18.0])
    assert curves["mean_energy_j"]["redq"].shape == (2, 1, 2)  # runs x tasks x evaluations


def test_the_nesting_is_the_one_benchmarls_own_writer_gives(runs, tmp_path):
    pytest.importorskip("benchmarl")
    import torch
    from benchmarl.experiment.logger import JsonWriter

    writer = JsonWriter(str(tmp_path), "bm.json", "benchmarl-masac", "paper", "marl_mec", 0)
    for i, e in enumerate([20.0, 18.0]):
        metrics = {"return": torch.tensor([-10 * e]), "energy_J": torch.tensor([e])}
        writer.write(total_frames=2000 * (i + 1), metrics=metrics, evaluation_step=i)
    theirs = json.loads((tmp_path / "bm.json").read_text())
    ours = marl_eval_data(runs[2:3])

    def shape(node, depth=0):
        if isinstance(node, dict):
            return {k: shape(v, depth + 1) for k, v in node.items()}
        return type(node).__name__ if not isinstance(node, list) else [type(x).__name__ for x in node]

    run_theirs = theirs["marl_mec"]["paper"]["benchmarl-masac"]["seed_0"]
    run_ours = ours["marl_mec"]["paper"]["benchmarl-masac"]["seed_0"]
    assert sorted(run_theirs) == sorted(run_ours)
    for step in ("step_0", "step_1"):
        assert run_theirs[step]["step_count"] == run_ours[step]["step_count"]
        for metric in ("return", "energy_J"):
            assert shape(run_theirs[step][metric]) == shape(run_ours[step][metric]) == ["float"]
            assert run_theirs[step][metric] == run_ours[step][metric]
