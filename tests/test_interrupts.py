"""Signals to a running reproduce/evaluate (local pool, and Ray), sent to a real
subprocess: Ctrl-C and SIGTERM stop it within seconds with one line saying how to resume,
what finished is kept, a second Ctrl-C does not hang it, and no worker outlives its
parent (SIGKILL included)."""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.measuring.evaluate import EPISODE_SCHEMA
from baselines.paper.experiment import load_runs
from baselines.runs.results_store import read_results

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="finds the workers through /proc")

# as from a terminal: SIGINT not ignored even if this test runs in the background
CODE = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler);"
        " from agents.cli import main; sys.exit(main(sys.argv[1:]))")
# long enough (hundreds of tasks, ~15 s on 2 fast cores) that the signal always comes
# in the middle: it is sent once the first record is written
REPRODUCE = ["reproduce", "--runs", "200", "--iterations", "50", "--pop-size", "20",
             "--algorithms", "gwo,ga", "--no-figures"]
EVALUATE = ["evaluate", "--agents", "straight,ga", "--episodes", "200",
            "--planner-iterations", "20", "--planner-pop-size", "20", "--no-figures"]
STOP_SECONDS = 20  # a loaded 2-core machine; before the fix: minutes, or never


def _start(argv):
    return subprocess.Popen([sys.executable, "-c", CODE, *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for_records(proc, path: Path, n: int = 1) -> None:
    deadline = time.time() + 180
    while time.time() < deadline:
        if path.exists() and path.read_bytes().count(b"\n") >= 1 + n:
            return
        if proc.poll() is not None:
            pytest.fail(f"exited early ({proc.returncode}): {proc.communicate()[1][-2000:]}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no record within 180 s")


def _descendants(pid: int) -> list[int]:
    children = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            ppid = int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid:
            children += [int(entry), *_descendants(int(entry))]
    return children


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _assert_all_gone(pids: list[int], within: float = 10.0) -> None:
    deadline = time.time() + within
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    alive = [p for p in pids if _alive(p)]
    for p in alive:  # leave nothing behind, then fail
        os.kill(p, signal.SIGKILL)
    assert not alive, f"workers {alive} outlived their parent"


def _stop(proc, send) -> tuple[int, str, float]:
    start = time.time()
    send()
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("still running 60 s after the signal")
    return proc.returncode, err, time.time() - start


def _check_message(err: str, command: str, argv: list[str], signame: str, path: Path,
                   kept: int) -> None:
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert "Traceback" not in err, err[-3000:]
    assert last.startswith(f"uav-tw {command}: interrupted by {signame}; {kept} of 400"
                           f" records kept in {path}; resume with: "), last
    assert last.endswith(f"resume with: uav-tw {shlex.join(argv)}"), last


@pytest.mark.parametrize("workers", ["2", "1"])
def test_ctrl_c_stops_at_once_keeps_the_records_and_says_how_to_resume(tmp_path, workers):
    out = tmp_path / "rep"
    argv = [*REPRODUCE, "--workers", workers, "--out", str(out)]
    proc = _start(argv)
    _wait_for_records(proc, out / "runs.jsonl")
    workers_pids = _descendants(proc.pid)
    assert len(workers_pids) == (2 if workers == "2" else 0)
    code, err, seconds = _stop(proc, lambda: os.killpg(proc.pid, signal.SIGINT))  # a terminal
    assert code == 130, err[-3000:]
    assert seconds < STOP_SECONDS
    kept = load_runs(out / "runs.jsonl")  # every line whole and valid
    assert 1 <= len(kept) < 400
    _check_message(err, "reproduce", argv, "SIGINT", out / "runs.jsonl", len(kept))
    _assert_all_gone(workers_pids)
    assert not (out / "sweep.lock").exists()


def test_sigterm_stops_at_once_and_kills_the_workers(tmp_path):
    out = tmp_path / "rep"
    argv = [*REPRODUCE, "--workers", "2", "--out", str(out)]
    proc = _start(argv)
    _wait_for_records(proc, out / "runs.jsonl")
    workers_pids = _descendants(proc.pid)
    code, err, seconds = _stop(proc, lambda: os.kill(proc.pid, signal.SIGTERM))  # parent only
    assert code == 143, err[-3000:]
    assert seconds < STOP_SECONDS
    _check_message(err, "reproduce", argv, "SIGTERM", out / "runs.jsonl",
                   len(load_runs(out / "runs.jsonl")))
    _assert_all_gone(workers_pids)


def test_a_second_ctrl_c_does_not_hang(tmp_path):
    out = tmp_path / "rep"
    proc = _start([*REPRODUCE, "--workers", "2", "--out", str(out)])
    _wait_for_records(proc, out / "runs.jsonl")
    workers_pids = _descendants(proc.pid)

    def twice():
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)

    code, err, seconds = _stop(proc, twice)
    assert code in (130, -signal.SIGINT), err[-3000:]  # by our handler, or during exit
    assert seconds < STOP_SECONDS
    _assert_all_gone(workers_pids)
    load_runs(out / "runs.jsonl", repair=True)  # still a valid file


def test_workers_die_when_the_parent_is_killed(tmp_path):
    out = tmp_path / "rep"
    proc = _start([*REPRODUCE, "--workers", "2", "--out", str(out)])
    _wait_for_records(proc, out / "runs.jsonl")
    workers_pids = _descendants(proc.pid)
    assert len(workers_pids) == 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _assert_all_gone(workers_pids)  # before: they finished their task and blocked forever
    proc.communicate(timeout=30)  # nobody holds its pipes any more


def test_ctrl_c_stops_an_evaluation(tmp_path):
    out = tmp_path / "ev"
    argv = [*EVALUATE, "--workers", "2", "--out", str(out)]
    proc = _start(argv)
    path = out / "episodes.jsonl"
    _wait_for_records(proc, path)
    workers_pids = _descendants(proc.pid)
    code, err, seconds = _stop(proc, lambda: os.killpg(proc.pid, signal.SIGINT))
    assert code == 130, err[-3000:]
    assert seconds < STOP_SECONDS
    kept = read_results(path, EPISODE_SCHEMA)
    _check_message(err, "evaluate", argv, "SIGINT", path, len(kept))
    _assert_all_gone(workers_pids)


# a parent that starts one child running the pool initializer, then waits
_PARENT = (
    "import multiprocessing as mp, os, sys, time\n"
    "from baselines.runs.worker_pool import die_with_parent\n"
    "def child(parent, use_prctl):\n"
    "    die_with_parent(parent, use_prctl)\n"
    "    print(os.getpid(), flush=True)\n"
    "    time.sleep(120)\n"
    "if __name__ == '__main__':\n"
    "    p = mp.get_context('fork').Process(target=child,"
    " args=(os.getpid(), sys.argv[1] == 'prctl'))\n"
    "    p.start()\n"
    "    p.join()\n"
)


@pytest.mark.parametrize("how", ["prctl", "watch"])
def test_the_initializer_ends_the_worker_with_its_parent(tmp_path, how):
    script = tmp_path / "parent.py"
    script.write_text(_PARENT)
    proc = subprocess.Popen([sys.executable, str(script), how], stdout=subprocess.PIPE,
                            text=True, start_new_session=True)
    child = int(proc.stdout.readline())
    assert _alive(child)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _assert_all_gone([child], within=5.0)


def test_sigterm_stops_a_sweep_on_ray(tmp_path):
    """Ray's core replaces SIGTERM's handler with one that aborts (before: exit -6, a
    stack dump, no resume line), and a handler's exception inside ``ray.wait`` came out
    as a SystemError."""
    pytest.importorskip("ray")
    out = tmp_path / "rep"
    argv = [*REPRODUCE, "--workers", "2", "--backend", "ray", "--out", str(out)]
    proc = _start(argv)
    _wait_for_records(proc, out / "runs.jsonl")
    code, err, seconds = _stop(proc, lambda: os.kill(proc.pid, signal.SIGTERM))
    assert code == 143, err[-3000:]
    assert seconds < STOP_SECONDS
    _check_message(err, "reproduce", argv, "SIGTERM", out / "runs.jsonl",
                   len(load_runs(out / "runs.jsonl")))


def test_a_signal_never_cuts_a_record_short():
    """Inside ``deferred`` (a record being written) the signal waits for the block's end;
    outside it is raised at once; the handlers are put back afterwards."""
    from baselines.runs.worker_pool import StopSignals, SweepInterrupted

    before = signal.getsignal(signal.SIGTERM)
    steps = []
    with pytest.raises(SweepInterrupted) as exc, StopSignals() as stop:
        with stop.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            steps.append("written")
        steps.append("not reached")
    assert steps == ["written"] and exc.value.exit_code == 143
    # SIGINT as from a terminal: a background job (nohup ... &) inherits it ignored, and
    # StopSignals rightly leaves an ignored signal alone
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(SweepInterrupted), StopSignals():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
    finally:
        signal.signal(signal.SIGINT, old_int)
    assert signal.getsignal(signal.SIGTERM) is before


def test_ctrl_c_stops_a_benchmark_with_one_line():
    """A command that is not a resumable sweep (here ``bench env``) stops on Ctrl-C with
    one line and exit code 130, not a traceback."""
    proc = _start(["bench", "env", "--seconds", "120", "--no-startup", "--batch-sizes", "1"])
    time.sleep(10)  # past the imports: building the rows or measuring them
    assert proc.poll() is None, proc.communicate()[1][-2000:]
    code, err, seconds = _stop(proc, lambda: os.killpg(proc.pid, signal.SIGINT))
    assert code == 130, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    assert err.strip().splitlines()[-1] == "uav-tw bench: interrupted by Ctrl-C"
    assert seconds < STOP_SECONDS


def _swallowed_sweep(tmp_path, swallow):
    """A serial sweep of 5 tasks whose second task takes a SIGTERM inside ``swallow``."""
    from baselines.runs.results_store import RecordSchema
    from baselines.runs.sweep import Sweep, run_resumable

    ran = []

    def task(args):
        _, n = args
        ran.append(n)
        if n == 1:
            swallow(lambda: (os.kill(os.getpid(), signal.SIGTERM), time.sleep(0.05)))
        return {"n": n}

    sweep = Sweep(command="test", config={"count": 5}, extent="count", file_name="r.jsonl",
                  schema=RecordSchema({"n": "int"}, ("n",)), tasks=[(n,) for n in range(5)])
    return ran, lambda: run_resumable(tmp_path, sweep, task, workers=1, progress=False,
                                      label="t")


def _in_a_library_catching_everything(send):
    try:
        send()
    except Exception:  # what a library's broad except does to the handler's raise
        pass


class _Finalized:
    def __init__(self, send):
        self.send = send

    def __del__(self):
        self.send()


def _in_a_finalizer(send):
    _Finalized(send)  # dropped at once: its __del__ runs here


@pytest.mark.parametrize("swallow", [_in_a_library_catching_everything, _in_a_finalizer])
def test_a_signal_swallowed_where_it_landed_still_stops_the_sweep_at_the_next_record(
        tmp_path, swallow, capfd):
    """Seen in CI: a Ctrl-C that landed in numba's first compile of a kernel (a ctypes
    callback of llvmlite) was swallowed and the sweep ran to its end with status 0. The
    sweep now stops after the record of the task the signal came in, keeping it."""
    from baselines.runs.worker_pool import SweepInterrupted

    ran, run = _swallowed_sweep(tmp_path, swallow)
    with pytest.raises(SweepInterrupted) as exc:
        run()
    assert ran == [0, 1] and exc.value.kept == 2 and exc.value.exit_code == 143
    assert "Exception ignored" not in capfd.readouterr().err  # deferred, not raised there


def test_a_signal_in_numbas_code_or_a_finalizer_is_deferred_not_raised_there():
    """The frames where a raise would be swallowed: numba's and llvmlite's Python code
    (its compiler, llvmlite's ctypes callbacks) and finalizers, anywhere on the stack."""
    import numba

    from baselines.runs.worker_pool import _swallowing

    assert not _swallowing(sys._getframe())
    inside = {}
    code = compile("import sys\nframe = sys._getframe()\n",
                   os.path.join(os.path.dirname(numba.__file__), "core", "compiler.py"), "exec")
    exec(code, inside)
    assert _swallowing(inside["frame"])

    class Dropped:
        def __del__(self):
            inside["del"] = _swallowing(sys._getframe())

    Dropped()
    assert inside["del"] is True


def test_a_ctrl_c_that_lands_in_a_finalizer_is_sent_again_and_stops_the_command(capfd):
    """A command that is not a sweep (bench, train, plan, render): the Ctrl-C a finalizer
    would swallow comes again 0.1 s later and raises ``KeyboardInterrupt`` outside it."""
    from baselines.runs.worker_pool import ctrl_c_outside_compiles

    old = signal.signal(signal.SIGINT, signal.default_int_handler)  # as from a terminal
    reached = []
    try:
        with pytest.raises(KeyboardInterrupt), ctrl_c_outside_compiles():
            _in_a_finalizer(lambda: os.kill(os.getpid(), signal.SIGINT))
            reached.append("past the finalizer")
            time.sleep(5)  # the signal comes again in here
            reached.append("not reached")
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, old)
    assert reached == ["past the finalizer"]
    assert "Exception ignored" not in capfd.readouterr().err
