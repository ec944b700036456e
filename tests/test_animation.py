"""Animations of planar mechanisms: the geometry of the chain, the frames' times, the GIF
(written whole or not at all) and ``pendulum animate``."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from PIL import Image

import pendulum
from pendulum.cli import main
from pendulum.paper import animation, figures


@pytest.fixture(scope="module")
def arm2_run():
    arm = pendulum.mechanism("arm2")
    return arm.simulate([0.6, -0.4, 0.0, 0.0], K=arm.lq_gains(20, 20, 1), t_final=1.0)


def test_joint_positions_of_relative_angles():
    # q1 measured from straight down, q2 from link 1: a quarter turn of the first joint lays the
    # chain out horizontally; of the second, bends link 2 at a right angle to link 1
    np.testing.assert_allclose(
        figures.joint_positions([math.pi / 2, 0.0], [1.0, 2.0]), [[0, 0], [1, 0], [3, 0]], atol=1e-15
    )
    np.testing.assert_allclose(
        figures.joint_positions([0.0, math.pi / 2], [1.0, 2.0]), [[0, 0], [0, -1], [2, -1]], atol=1e-15
    )
    # the paper's pendulum upright at theta = pi; a batch of poses broadcasts
    up = figures.joint_positions(np.array([[0.0], [math.pi]]), [0.15])
    np.testing.assert_allclose(up[:, -1], [[0, -0.15], [0, 0.15]], atol=1e-15)
    with pytest.raises(ValueError, match=r"q must be \(\.\.\., n\) with n = len\(lengths\) = 2"):
        figures.joint_positions([0.0, 0.0, 0.0], [1.0, 2.0])


def test_link_lengths_from_the_parameters():
    np.testing.assert_array_equal(figures.link_lengths_of("pendulum"), [0.15])
    np.testing.assert_array_equal(figures.link_lengths_of("arm3", {"L2": 0.3}), [0.15, 0.3, 0.15])
    with pytest.raises(ValueError, match="L2"):
        figures.link_lengths_of("arm2", {"L2": -1.0})


def test_frames_subsample_the_records_to_the_frame_rate():
    t = np.arange(1001) * 1e-3  # 1 s at dt = 1 ms
    np.testing.assert_array_equal(animation.frame_indices(t), np.arange(26) * 40)
    np.testing.assert_array_equal(animation.frame_indices(t, fps=25, speed=2.0), np.arange(13) * 80)
    assert len(animation.frame_indices(t[::10])) == 26  # --record-every 10: the nearest record
    with pytest.raises(ValueError, match="fps must be in"):
        animation.frame_indices(t, fps=0.0)
    with pytest.raises(ValueError, match="more than 1500"):
        animation.frame_indices(np.arange(100_001) * 1e-3)


def test_gif_of_arm2_has_a_frame_every_40_ms(arm2_run, tmp_path):
    out = figures.animate(arm2_run, "arm2", tmp_path / "run.gif", dpi=50)
    assert out == tmp_path / "run.gif" and [p.name for p in tmp_path.iterdir()] == ["run.gif"]
    with Image.open(out) as gif:
        assert (gif.n_frames, gif.size) == (26, (200, 200))
        assert gif.info["duration"] == 40 and gif.info["loop"] == 0


def test_a_failed_gif_leaves_the_old_file(arm2_run, tmp_path, monkeypatch):
    out = tmp_path / "run.gif"
    out.write_bytes(b"old")

    def full_disk(self, fp, *args, **kwargs):
        fp.write(b"GIF89a")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Image.Image, "save", full_disk)
    with pytest.raises(OSError, match="No space left"):
        figures.animate(arm2_run, "arm2", out, dpi=20)
    assert out.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["run.gif"]


def test_without_a_file_an_animation_for_a_notebook(arm2_run):
    from matplotlib.animation import FuncAnimation

    short = pendulum.mechanism("arm2").simulate(K=np.full((2, 2), 4.0), t_final=0.2)
    anim = figures.animation(short, "arm2", fps=10)
    assert isinstance(anim, FuncAnimation)
    assert anim.to_jshtml().count("frames[") >= 3  # 0, 0.1, 0.2 s


def test_the_pendulum_of_the_paper_api_and_bad_arguments(tmp_path):
    run = pendulum.simulate(pendulum.Controller.lq(20, 20, 1), t_final=0.4)
    with Image.open(figures.animate(run, "pendulum", tmp_path / "p.gif", dpi=20)) as gif:
        assert gif.n_frames == 11
    with pytest.raises(ValueError, match=r"out must be a \.gif file"):
        figures.animate(run, "pendulum", tmp_path / "p.png")
    with pytest.raises(ValueError, match=r"trajectory must hold \(S, 2\) joint angles of arm2"):
        figures.animate(run, "arm2", tmp_path / "p.gif")
    with pytest.raises(ValueError, match="link_lengths must be 1 finite lengths > 0"):
        figures.animate(run, "pendulum", tmp_path / "p.gif", link_lengths=[0.0])


def test_cli_animate_writes_the_gif(tmp_path, capsys):
    out = tmp_path / "run.gif"
    assert main(["animate", "--model", "arm2", "--t-final", "1", "--x0", "0.5", "-0.3", "0", "0",
                 "--Q1", "5", "--dpi", "40", "--out", str(out)]) == 0  # fmt: skip
    assert capsys.readouterr().out == f"arm2: 26 frames at 25 fps over t = 0 .. 1 s; wrote {out}\n"
    with Image.open(out) as gif:
        assert (gif.n_frames, gif.size) == (26, (160, 160))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--out", "run.png"], "--out must be a .gif file, got 'run.png'"),
        (["--out", "r.gif", "--fps", "0"], "fps must be in (0, 50], got 0.0"),
        (["--out", "r.gif", "--t-final", "100"], "the animation would have 2501 frames, more than 1500"),
        (["--out", "r.gif", "--param", "L1=0"], "L1"),
        (["--out", "r.gif", "--m", "0.2"], "unrecognized arguments: --m 0.2"),
    ],
)
def test_cli_animate_bad_input_is_one_line(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["animate", "--model", "arm2", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and list(tmp_path.iterdir()) == []


def test_cli_animate_without_pillow_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "PIL", None)  # import PIL raises ImportError
    assert main(["animate", "--model", "arm2", "--out", str(tmp_path / "r.gif")]) == 2
    assert capsys.readouterr().err == (
        "pendulum: error: animate writes the GIF with Pillow, which is not installed: pip install pillow\n"
    )
