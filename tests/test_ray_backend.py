"""--backend ray: the same tables as the local pool, and resuming across backends."""

from __future__ import annotations

import pytest

pytest.importorskip("ray")

from baselines.paper.experiment import ExperimentConfig, load_runs, run_experiment, summarise

CFG = ExperimentConfig(runs=2, algorithms=("gwo", "ga"), iterations=3, pop_size=8)


def _rows(records):
    rows = summarise(records, CFG.algorithms)
    for r in rows:
        r.pop("wall_time")
    return rows


def test_ray_backend_gives_the_local_table_and_resumes_a_local_sweep(tmp_path):
    local = run_experiment(CFG, tmp_path / "local", workers=1, progress=False)
    on_ray = run_experiment(CFG, tmp_path / "ray", workers=2, progress=False, backend="ray")
    assert _rows(on_ray) == _rows(local)
    # a local sweep killed after two records (and half a third), finished on Ray
    path = tmp_path / "mixed" / "runs.jsonl"
    run_experiment(CFG, tmp_path / "mixed", workers=1, progress=False)
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0] + lines[1] + lines[2] + lines[3][:30])  # lines[0]: the header
    resumed = run_experiment(CFG, tmp_path / "mixed", workers=2, progress=False,
                             backend="ray")
    keys = [(r["run"], r["algorithm"]) for r in load_runs(path)]
    assert len(keys) == len(set(keys)) == 4  # nothing lost, nothing counted twice
    assert _rows(resumed) == _rows(local)


def test_unknown_backend_is_refused(tmp_path):
    with pytest.raises(ValueError, match="backend must be one of"):
        run_experiment(CFG, tmp_path, workers=1, progress=False, backend="spark")
