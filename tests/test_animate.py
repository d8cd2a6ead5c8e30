"""The walker's animation (``tc.animate``, ``tcaacg animate``): the file holds one frame per
``1/fps`` of the walk's own time at the asked size, and what a frame draws is the stride at
that time: the coil is as long as the spring's extension r(t), the legs as long as the model's."""

import numpy as np
import pytest
from conftest import P2, P2_START
from PIL import Image

import tcaacg_jax as tc
from tcaacg_jax.cli import main
from tcaacg_jax.plots import animation

FPS, DPI = 10.0, 20  # few, small frames: the tests check counts and geometry, not looks


@pytest.fixture(scope="module")
def p2_strides(p2):
    return animation.walk_strides(P2_START, p2, 2)


def test_gif_has_a_frame_per_tick_of_the_walks_time_at_the_asked_size(tmp_path, p2, p2_strides):
    path = tmp_path / "walk.gif"
    frames = tc.animate(P2_START, p2, 2, path, fps=FPS, dpi=DPI)
    duration = sum(s.liftoff_time for s in p2_strides)  # two steps, liftoff to liftoff
    assert len(p2_strides) == 2 and all(s.status == tc.Status.OK for s in p2_strides)
    assert len(frames.t) == int(duration * FPS) + 1 and frames.t[-1] <= duration
    with Image.open(path) as gif:
        assert gif.n_frames == len(frames.t)
        assert gif.size == (8 * DPI, 3 * DPI)
        assert gif.info["duration"] == pytest.approx(1000 / FPS, abs=1)  # real time


def test_a_frame_draws_the_stride_at_its_time(p2, p2_strides):
    movie = animation.WalkerAnimation(p2_strides, p2, fps=FPS, dpi=DPI)
    f, s = movie.frames, p2_strides[1]
    d = float(tc.poincare_map(P2_START, p2)[1].step_length)  # the second step's stance toe is this far ahead
    # frames of the second step while the spring extends: in pushoff (SSP) and in double support
    for phase in (1, 2):
        k = int(np.nonzero((f.step == 1) & (f.phase == phase) & (f.r > 0.005))[0][0])
        movie.draw(k)
        coil = movie.coil_line.get_xydata()
        r = np.interp(f.t[k] - p2_strides[0].liftoff_time, s.t, s.r)
        assert np.linalg.norm(coil[-1] - coil[0]) == pytest.approx(r, rel=1e-9)
        assert coil[0] == pytest.approx([d, 0.0], abs=1e-9)
        leg, swing = movie.stance_leg.get_xydata(), movie.swing_leg.get_xydata()
        assert np.allclose(leg[0], coil[-1])  # the rigid leg starts where the coil ends
        assert np.linalg.norm(leg[1] - leg[0]) == pytest.approx(float(p2.l))
        assert np.linalg.norm(swing[1] - leg[1]) == pytest.approx(float(p2.l))
        if phase == 2:  # level ground: the front toe stands on it
            assert swing[1][1] == pytest.approx(0.0, abs=1e-4)
    movie.fig.clf()


def test_an_orbit_is_drawn_from_its_own_strides(p2, p2_strides):
    strides = animation.walk_strides(np.array([P2_START]), p2, 3)
    assert len(strides) == 3 and strides[0] is strides[2]
    np.testing.assert_array_equal(strides[0].r, p2_strides[0].r)


def test_a_fall_ends_the_film_with_its_status(p2):
    strides = animation.walk_strides(P2_START - np.array([0.5, 0.0, 0.0]), p2, 3)  # too slow: it falls back
    assert len(strides) == 1 and strides[0].status == tc.Status.FALL_BACK
    movie = animation.WalkerAnimation(strides, p2, fps=FPS, dpi=DPI)
    assert movie.frames.t[-1] <= strides[0].t[-1]  # the film ends with the fall
    movie.draw(len(movie.frames.t) - 1)
    assert movie.label.get_text().endswith("ends: " + tc.STATUS_NAMES[tc.Status.FALL_BACK])
    movie.fig.clf()


def test_cli_writes_the_animation(tmp_path, capsys, p2_strides):
    path = tmp_path / "walk.gif"
    q0 = ",".join(str(x) for x in P2_START)
    argv = ["animate", *[f"--{k}={v}" for k, v in P2.items()], f"--q0={q0}", "--steps", "2"]
    assert main([*argv, "--fps", str(FPS), "--dpi", str(DPI), "-o", str(path)]) == 0
    assert "2 steps of the walk from" in capsys.readouterr().out
    with Image.open(path) as gif:
        assert gif.n_frames == int(sum(s.liftoff_time for s in p2_strides) * FPS) + 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["-o", "{tmp}/walk.png"], "--output: an animation is written as .gif or .mp4"),
        (["-o", "{tmp}/walk.mp4"], "--output: writing .mp4 needs ffmpeg on the PATH"),
        (["-o", "{tmp}/missing/walk.gif"], "--output: folder {tmp}/missing does not exist"),
        (["--fps", "0"], "--fps: expected frames per second > 0"),
        (["--steps", "0"], "--steps: expected a whole number >= 1"),
        (["--k", "-1"], "--k: parameter k out of range"),
    ],
)
def test_cli_mistakes_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)  # as on a machine without ffmpeg
    monkeypatch.chdir(tmp_path)
    assert main(["animate", *[a.format(tmp=tmp_path) for a in argv]]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tcaacg: error: " + message.format(tmp=tmp_path)) and err.count("\n") == 1
    assert not list(tmp_path.iterdir())
