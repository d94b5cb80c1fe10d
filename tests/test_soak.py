"""``uav-tw bench soak``: it runs tiny here, and each of its checks catches what it checks
(the kill -9 / resume phase too: reproduce at its smallest, and a differing table fails)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.cli import main
from agents.measuring.soak import FAULT_PHASES, PHASES, format_soak_report, run_soak
from agents.measuring.soak_faults import compare_records, compare_tables, fault_reproduce
from agents.measuring.soak_invariants import check_observations, check_step
from agents.measuring.soak_report import FaultFigures, PhaseResult, SoakReport
from uav_timewindow_env import BatchedEnv, make_config


def test_soak_command_runs_tiny(capsys):
    assert main(["bench", "soak", "--batched-steps", "3000", "--env-steps", "300"]) == 0
    text = capsys.readouterr().out
    assert "| batched | 3," in text and "| env | 3" in text
    assert text.rstrip().endswith("all invariants held")


def test_soak_counts_what_it_flew():
    report = run_soak({"batched": 2000, "env": 0}, seed=1)
    (phase,) = report.phases
    assert phase.name == "batched" and report.ok
    assert 2000 <= phase.uav_steps < 2000 + 128 * 4  # stops within one step of the size
    assert phase.episodes >= 128 and 1 <= phase.scenarios <= phase.episodes
    assert set(PHASES) == {"batched", "env", *FAULT_PHASES}


@pytest.fixture
def stepped():
    """A batch after one step, with the snapshot from before it."""
    rng = np.random.default_rng(0)
    env = BatchedEnv([make_config("paper").sample(rng) for _ in range(2)])
    core = env.core
    before = {"pos": core.pos.copy(), "psi": core.psi.copy(), "flying": core.flying}
    out = env.step(rng.uniform(-1.0, 1.0, (2, 4, 3)))
    assert check_step(core, before, out.reward, out.parts, out.events.arrived) == []
    return env, before, out


def violations(env, before, out):
    return check_step(env.core, before, out.reward, out.parts, out.events.arrived)


def test_check_step_catches_a_speed_above_v_max(stepped):
    env, before, out = stepped
    env.core.speed = env.core.speed.copy()
    env.core.speed[1, 2] = 3.5
    found = violations(env, before, out)
    assert any("slot 1 uav 2: speed outside [v_min, v_max]" in m for m in found)


def test_check_step_catches_a_sharp_turn_and_a_wrong_heading(stepped):
    env, before, out = stepped
    core = env.core
    disp = core.pos[0, 0] - before["pos"][0, 0]
    c, s = math.cos(2.0), math.sin(2.0)  # turn the flown segment by 2 rad (> 60 deg)
    core.pos = core.pos.copy()
    core.pos[0, 0, :2] = before["pos"][0, 0, :2] + [c * disp[0] - s * disp[1],
                                                    s * disp[0] + c * disp[1]]
    found = violations(env, before, out)
    assert any("slot 0 uav 0: heading change above" in m for m in found)
    assert any("slot 0 uav 0: reported heading is not the segment's" in m for m in found)


def test_check_step_catches_a_steep_climb_and_a_wrong_length(stepped):
    env, before, out = stepped
    core = env.core
    core.pos = core.pos.copy()
    core.pos[1, 3, 2] += 5.0
    found = violations(env, before, out)
    assert any("slot 1 uav 3: segment climbs steeper than max_climb" in m for m in found)
    assert any("slot 1 uav 3: segment length is not v dt" in m for m in found)


def test_check_step_catches_a_frozen_uav_that_moves_and_bad_rewards(stepped):
    env, before, out = stepped
    before["flying"] = before["flying"].copy()
    before["flying"][0, 1] = False  # as if its flight had ended before this step
    out.reward[1, 0] = np.nan
    out.parts["window"][0, 3] = np.inf
    found = violations(env, before, out)
    assert any("slot 0 uav 1: moved after its flight ended" in m for m in found)
    assert any("slot 1 uav 0: reward not finite" in m for m in found)
    assert any("slot 0 uav 3: reward part window not finite" in m for m in found)


def test_check_observations():
    obs = np.zeros((2, 4, 28), dtype=np.float32)
    assert check_observations(obs, 2, 4, 28) == []
    obs[1, 2, 5] = 1.5
    obs[0, 0, 0] = np.nan
    found = check_observations(obs, 2, 4, 28)
    assert any("slot 1 uav 2: observation outside Box(-1, 1)" in m for m in found)
    assert any("slot 0 uav 0: observation outside" in m for m in found)
    assert "want float32" in check_observations(obs.astype(np.float64), 2, 4, 28)[0]


def test_a_violation_fails_the_report(monkeypatch):
    import agents.measuring.soak_invariants as soak_invariants

    monkeypatch.setattr(soak_invariants, "check_step", lambda *a: ["slot 0 uav 0: planted"])
    report = run_soak({"batched": 600}, seed=0)
    assert not report.ok and report.phases[0].n_violations >= 1
    text = format_soak_report(report)
    assert "- batched: batched step 1: slot 0 uav 0: planted" in text
    assert text.endswith("INVARIANTS BROKEN (see above)")


def test_fault_phase_kills_and_resumes_reproduce_at_its_smallest():
    """12 runs of one algorithm on 2 workers, 50 generations of 50 so that runs remain
    when the first record is written (some 30 s; each uav-tw run bounded at 120 s):
    killed then, its workers gone with it, the resumed tables equal."""
    phase = fault_reproduce(12, 0, algorithms="gwo", workers=2, timeout=120, iterations=50,
                            pop_size=50)
    assert phase.violations == [] and phase.n_violations == 0
    f = phase.fault
    assert f.checks == 1 and f.survivors == 0 and f.children >= 1
    kept = int(f.kept.split()[0])
    assert 1 <= kept < 12, f.kept  # killed mid-sweep, not after it
    assert 0 < f.killed_at and f.resume > 0
    text = format_soak_report(SoakReport([phase]))
    assert "| faults-reproduce |" in text and "| yes |" in text
    assert text.endswith("all invariants held")


TABLE = """# Table 3

| algorithm | runs | mean | wall time per run (s) |
|---|---:|---:|---:|
| gwo | 3 | 12.13 | 7.91 |
| pso | 3 | 16.02 | 8.02 |
"""


def test_a_differing_table_or_record_fails_the_fault_check(tmp_path):
    slower = TABLE.replace("7.91", "9.50")  # timings may differ
    assert compare_tables(TABLE, slower, "table3.md") == []
    found = compare_tables(TABLE, TABLE.replace("16.02", "16.03"), "table3.md")
    assert len(found) == 1 and found[0].startswith("table3.md line 6:")
    assert "16.03" in found[0]
    assert compare_tables(TABLE, TABLE + "| ga | 3 | 1.0 | 2.0 |\n", "t")  # a row more

    def write(name, records):
        path = tmp_path / name
        path.write_text("".join(json.dumps(r) + "\n" for r in records))
        return path

    head = {"sweep": "x", "identity": {"seed": 0}}
    recs = [{"run": r, "algorithm": "gwo", "fitness": r + 0.5, "wall_time": r} for r in (0, 1)]
    a = write("a.jsonl", [head, *recs])
    assert compare_records(a, write("b.jsonl", [head, recs[1], {**recs[0], "wall_time": 9}])) == []
    found = compare_records(a, write("c.jsonl", [head, recs[0], {**recs[1], "fitness": 2.0}]))
    assert found == ["a.jsonl: record {'algorithm': 'gwo', 'run': 1} differs in ['fitness']"]
    found = compare_records(a, write("d.jsonl", [head, recs[0], recs[0]]))
    assert any("duplicate record" in m for m in found)
    assert any("{'algorithm': 'gwo', 'run': 1} missing after the resume" in m for m in found)

    phase = PhaseResult("faults-reproduce", fault=FaultFigures(checks=1))
    phase.add(found, "uninterrupted against resumed")
    text = format_soak_report(SoakReport([phase]))
    assert "| no |" in text and text.endswith("INVARIANTS BROKEN (see above)")
