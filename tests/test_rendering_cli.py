"""Rendering (matplotlib, off-screen) and the ``uav-tw`` command line."""

from __future__ import annotations

import pickle
import subprocess
import sys
from typing import ClassVar

import gymnasium
import numpy as np
import pytest

import uav_timewindow_env as U
from agents.cli import build_parser, main
from uav_timewindow_env.rendering import save_gif


def test_rgb_array_render_frames():
    env = U.parallel_env(preset="paper", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert isinstance(first, np.ndarray)
    assert first.ndim == 3 and first.shape[2] == 3 and first.dtype == np.uint8
    assert first.shape[0] > 100 and first.shape[1] > 100
    assert first.min() < first.max()  # something was drawn
    for _ in range(5):
        env.step({a: np.array([0.5, 0.5, 1.0], dtype=np.float32) for a in env.agents})
    later = env.render()
    assert later.shape == first.shape and later.dtype == np.uint8
    assert not np.array_equal(first, later)  # the paths grew
    # a pickled env drops its figure and redraws on demand
    clone = pickle.loads(pickle.dumps(env))
    again = clone.render()
    assert again.shape == first.shape
    env.close()
    clone.close()


def test_gym_view_renders():
    env = gymnasium.make(U.GYM_ID, render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    env.close()


def test_render_without_mode_returns_none_and_before_reset_raises():
    env = U.parallel_env(preset="paper")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None
    env2 = U.parallel_env(preset="paper", render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="before reset"):
        env2.render()


def test_save_gif(tmp_path):
    frames = [np.full((8, 10, 3), v, dtype=np.uint8) for v in (0, 120, 255)]
    path = save_gif(frames, tmp_path / "sub" / "x.gif", fps=5)
    data = path.read_bytes()
    assert data[:4] == b"GIF8"
    from PIL import Image

    with Image.open(path) as im:
        assert im.size == (10, 8)
        assert im.n_frames == 3
    with pytest.raises(ValueError, match="at least one frame"):
        save_gif([], tmp_path / "none.gif")


def test_cli_render_writes_gif(tmp_path, capsys):
    out = tmp_path / "e.gif"
    rc = main(["render", "--seed", "0", "--out", str(out)])
    assert rc == 0
    data = out.read_bytes()
    assert data[:4] == b"GIF8"
    text = capsys.readouterr().out
    assert "wrote" in text and str(out.resolve()) in text
    for i in range(4):
        assert f"uav_{i}:" in text
    from PIL import Image

    with Image.open(out) as im:
        n = im.n_frames
    assert n >= 2
    assert f"wrote {n} frames" in text


@pytest.mark.parametrize(
    "argv",
    [
        ["render", "--seed", "-1"],
        ["render", "--preset", "mars"],
        ["render", "--fps", "0"],
        ["bench", "env", "--batch-sizes", "0,4"],
        ["fly"],
        [],
    ],
)
def test_cli_rejects_bad_arguments(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_cli_parses_bench():
    args = build_parser().parse_args(["bench", "env", "--batch-sizes", "1,8", "--seconds", "0.5"])
    assert args.batch_sizes == (1, 8) and args.seconds == 0.5 and args.preset == "paper"


def test_rgb_array_leaves_the_users_backend_and_pyplot_alone():
    """Off-screen frames come from the renderer's own Figure and Agg canvas: a user's
    backend (here ``svg``) stays set, ``pyplot`` is not imported, and once the user has
    imported it, no figure of ours appears among theirs."""
    code = "\n".join([
        "import sys, matplotlib",
        "matplotlib.use('svg')",
        "import uav_timewindow_env as U",
        "env = U.parallel_env(preset='paper', render_mode='rgb_array')",
        "env.reset(seed=0)",
        "assert env.render().shape[2] == 3",
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()",
        "assert 'matplotlib.pyplot' not in sys.modules",
        "import matplotlib.pyplot as plt",
        "env.step({a: [0.0, 0.0, 0.0] for a in env.agents})",
        "env.render()",
        "env.close()",
        "assert plt.get_fignums() == [] and matplotlib.get_backend() == 'svg'",
        "print('backend kept')",
    ])
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip() == "backend kept"


class CountingRenderer:
    """Stands in for :class:`Renderer` (no window, headless): counts the frames drawn."""

    made: ClassVar[list[CountingRenderer]] = []

    def __init__(self, interactive: bool = False, size=(800, 520)) -> None:
        self.interactive = interactive
        self.trail_lengths: list[int] = []
        CountingRenderer.made.append(self)

    def draw(self, scenario, trails, status, names=None, arrival_times=None):
        self.trail_lengths.append(len(trails))
        return np.zeros((2, 2, 3), dtype=np.uint8)

    def close(self) -> None:
        pass


def test_human_mode_renders_on_reset_and_on_every_step(monkeypatch):
    from uav_timewindow_env import rendering

    monkeypatch.setattr(CountingRenderer, "made", [])
    monkeypatch.setattr(rendering, "Renderer", CountingRenderer)
    env = gymnasium.make(U.GYM_ID, render_mode="human")
    env.reset(seed=0)
    (renderer,) = CountingRenderer.made
    assert renderer.interactive and renderer.trail_lengths == [1]  # the start, drawn
    for _ in range(3):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert renderer.trail_lengths == [1, 2, 3, 4]
    assert env.render() is None  # human mode draws to its window, returns no frame
    env.reset(seed=1)
    assert renderer.trail_lengths[-1] == 1  # the new episode's start
    env.close()
    pz = U.parallel_env(preset="paper", render_mode="human")
    pz.reset(seed=0)
    assert CountingRenderer.made[-1].trail_lengths == [1]  # the PettingZoo env draws its reset
    pz.step({a: np.zeros(3, dtype=np.float32) for a in pz.agents})
    assert CountingRenderer.made[-1].trail_lengths == [1, 2]  # and its step, once each


def test_the_title_counts_uavs_by_their_real_status():
    from uav_timewindow_env import core as C
    from uav_timewindow_env.rendering import Renderer, status_counts

    status = np.array([C.ARRIVED, C.FLYING, C.TIMEOUT, C.CRASHED, C.COLLIDED, C.OUT_OF_BOUNDS,
                       C.TIMEOUT])
    assert status_counts(status) == "arrived 1   flying 1   timed out 2   failed 3"
    env = U.parallel_env(preset="paper", render_mode="rgb_array")
    env.reset(seed=0)
    renderer = Renderer()
    renderer.draw(env.scenario, np.array(env.unwrapped._trails),
                  np.array([C.ARRIVED, C.FLYING, C.TIMEOUT, C.CRASHED]))
    assert renderer.ax.get_title().endswith("arrived 1   flying 1   timed out 1   failed 1")
    renderer.close()
