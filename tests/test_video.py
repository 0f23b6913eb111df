"""Videos of greedy episodes rendered in highway-env: the GIF of the command line, and the one logged at evaluations
to each logger (CSV: a file in the run directory; TensorBoard: an image summary; W&B offline: a media file)."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
from tensorboard.backend.event_processing.event_accumulator import IMAGES, EventAccumulator

import pytest
from conftest import cli, rows, train
from omegaconf import OmegaConf

from trl_torchrl import checkpoint, zoo
from trl_torchrl.apps.video import main as video_main
from trl_torchrl.config import EnvConfig
from trl_torchrl.learn.video import VIDEO_SIZE, record_episode

# highway-env's loop, one scene: evaluations land on distinct frame counts, so the schedule is exact; 2 s episodes
VIDEO = ["env.backend=highway", "train.eval_backend=highway", "train.video_every=1", "env.duration=2"]


def test_render_and_gif(tmp_path):
    out = record_episode("right", tmp_path / "right.gif", seed=0, duration=3)
    frames = imageio.mimread(tmp_path / "right.gif")
    assert out["frames"] == 61  # 3 decisions x 20 frames + the first
    assert len(frames) > 20 and frames[0].shape == (600, 600, 3)  # GIF merges only identical frames
    assert len(np.unique(frames[0].reshape(-1, 3), axis=0)) > 3  # road, lines, vehicles: not a blank canvas


def test_video_command_prints_only_its_result(tmp_path, monkeypatch):
    # a process: SDL picks its video driver once per process; without a desktop its default one printed a false
    # "error: XDG_RUNTIME_DIR is invalid" although the GIF was written
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    monkeypatch.delenv("XDG_RUNTIME_DIR", raising=False)
    out = cli("trl_torchrl.apps.video", "--task", "right", "--out", str(tmp_path / "right.gif"))
    assert out.returncode == 0 and out.stderr == "", out.stderr
    assert out.stdout.startswith(f"{tmp_path / 'right.gif'}: ") and " frames, the ego " in out.stdout
    assert out.stdout.count("\n") == 1 and (tmp_path / "right.gif").exists()


def one_line_error(argv: list[str], capsys) -> str:
    """The video command's error for `argv`: exit status 2, one line on stderr, no traceback."""
    with pytest.raises(SystemExit) as exit_:
        video_main(argv)
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and "\n" not in err and "Traceback" not in err, err
    return err


def test_video_bad_task_and_checkpoints_are_one_line(tmp_path, capsys):
    out = tmp_path / "episode.gif"
    assert "invalid choice: 'lefty' (choose from 'left', 'straight', 'right')" in one_line_error(
        ["--task", "lefty", "--out", str(out)], capsys)
    (tmp_path / "afile").write_text("kept")
    assert one_line_error(["--out", str(tmp_path / "afile" / "x.gif")], capsys) == (
        f"error: --out {tmp_path / 'afile' / 'x.gif'}: cannot make its folder (File exists: {tmp_path / 'afile'}): "
        "pick another --out")
    assert one_line_error(["--seed", "-1", "--out", str(tmp_path / "new" / "x.gif")], capsys) == (
        "error: --seed -1: give a scene stream seed >= 0")
    assert not (tmp_path / "new").exists()
    missing = tmp_path / "none.pt"
    assert one_line_error(["--checkpoint", str(missing), "--out", str(tmp_path / "new" / "x.gif")], capsys) == (
        f"error: no checkpoint at {missing}: check the path, or train one first")
    assert not (tmp_path / "new").exists()  # a refused command makes no folder
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    assert "is corrupt or not a torch file" in one_line_error(["--checkpoint", str(corrupt), "--out", str(out)],
                                                               capsys)
    env = OmegaConf.to_container(OmegaConf.structured(EnvConfig))
    odd = tmp_path / "odd.pt"
    checkpoint.save(odd, {"config": {"env": {**env, "extra": {"foo": 1}}}})  # a setting highway-env does not take
    assert "unknown highway-env config key(s) foo" in one_line_error(["--checkpoint", str(odd), "--out", str(out)],
                                                                      capsys)
    assert not out.exists()


def test_csv_videos_at_every_second_evaluation_and_the_end(tmp_path):
    # 5 episodes: evaluations after episodes 2 and 4, then the final one after episode 5
    out = train(tmp_path, *VIDEO, "train.video_every=2", "train.episodes=5", "run_name=v")
    assert out.returncode == 0, out.stderr[-2000:]
    videos = sorted((tmp_path / "v" / "logs" / "v" / "videos" / "eval").glob("video_*.gif"))
    frames_at = [int(r["frames"]) for r in rows(tmp_path / "v" / "episodes.csv")]
    assert sorted(int(p.stem.removeprefix("video_")) for p in videos) == [frames_at[3], frames_at[4]]
    gif = imageio.mimread(videos[0])
    assert gif[0].shape == (VIDEO_SIZE, VIDEO_SIZE, 3)
    assert len(gif) > 10  # every simulation frame: one per decision would be at most 3 in a 2 s episode


def test_tensorboard_event_file_holds_the_video(tmp_path):
    out = train(tmp_path, *VIDEO, "logger=tensorboard", "train.eval_every=0", "run_name=tb")
    assert out.returncode == 0, out.stderr[-2000:]
    (events,) = (tmp_path / "tb" / "logs").rglob("events.out.tfevents.*")
    acc = EventAccumulator(str(events.parent), size_guidance={IMAGES: 0})
    acc.Reload()
    assert "eval/video" in acc.Tags()[IMAGES]
    (image,) = acc.Images("eval/video")
    assert image.encoded_image_string.startswith(b"GIF8") and image.height == VIDEO_SIZE


def test_wandb_offline_writes_the_video_media_file(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    out = train(tmp_path, *VIDEO, "logger=wandb", "train.eval_every=0", "run_name=wb")
    assert out.returncode == 0, out.stderr[-2000:]
    (run,) = (tmp_path / "wb" / "wandb").glob("offline-run-*")
    media = list((run / "files" / "media" / "videos").rglob("*.gif"))
    assert len(media) == 1 and media[0].stat().st_size > 0


def test_video_every_is_not_negative(tmp_path):
    out = train(tmp_path, "train.video_every=-1")
    assert out.returncode == 2 and "train.video_every must be >= 0" in out.stderr


def test_each_member_of_a_k_run_logs_its_own_video(tmp_path):
    out = train(tmp_path, "train.seeds=[0,1]", "env.batch_size=4", "algo.compile=false", "train.eval_every=0",
                "train.video_every=1", "env.duration=2")
    assert out.returncode == 0, out.stderr[-2000:]
    for seed in (0, 1):
        run = f"left_dueling_scratch_seed{seed}"
        assert len(list((tmp_path / run / "logs" / run / "videos" / "eval").glob("video_*.gif"))) == 1, seed


def test_video_plays_a_checkpoint_on_its_own_task_unless_told(tmp_path, capsys):
    right = str(zoo.lookup("right", "dueling", "attention")[0])
    video_main(["--checkpoint", right, "--out", str(tmp_path / "own.gif")])
    assert capsys.readouterr().out.startswith(f"{tmp_path / 'own.gif'}: right, ")
    video_main(["--checkpoint", right, "--task", "left", "--out", str(tmp_path / "other.gif")])
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "note: the agent was trained on right, played here on left"
    assert out[1].startswith(f"{tmp_path / 'other.gif'}: left, ")


def test_video_out_that_is_no_video_file_stops_before_the_episode(tmp_path, capsys, monkeypatch):
    from trl_torchrl.apps import video

    monkeypatch.setattr(video, "record", lambda *a: pytest.fail("the episode was played"))
    with pytest.raises(SystemExit) as exit_:
        video_main(["--task", "left", "--out", str(tmp_path / "l3.txt")])
    assert exit_.value.code == 2 and "give a .gif (or .mp4) file name" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_video_refuses_to_replace_a_file(tmp_path, capsys):
    out = tmp_path / "episode.gif"
    out.write_bytes(b"an earlier episode")
    with pytest.raises(SystemExit) as exit_:
        video_main(["--task", "left", "--out", str(out)])
    assert exit_.value.code == 2 and "pass --overwrite to replace it" in capsys.readouterr().err
    assert out.read_bytes() == b"an earlier episode"
