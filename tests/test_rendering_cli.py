"""Rendering (matplotlib, off-screen) and the ``uav-tw`` command line."""

from __future__ import annotations

import pickle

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
