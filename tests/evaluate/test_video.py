"""Videos of a policy (``poil.evaluate.video``) decode to frames of their size."""

from poil.training.run import train
from tests.pendulum import DEMO_TASK, tiny_config


def test_a_video_decodes_to_frames_of_its_size(demo_path, tmp_path):
    import imageio.v2 as imageio

    from poil.envs.tasks import get_task
    from poil.evaluate.video import record, use_offscreen_gl
    from poil.policy import load_policy

    use_offscreen_gl()
    run = tmp_path / "run"
    train(tiny_config(demo_path, steps=20, chunk=20, eval_every=20), run, progress=False)
    policy = load_policy(run, 0)
    info = record(policy, get_task(DEMO_TASK), tmp_path / "v.mp4", episodes=1, size=(96, 64))
    reader = imageio.get_reader(tmp_path / "v.mp4", "ffmpeg")
    frames = [f for f in reader]  # not list(): its length hint is inf
    assert len(frames) == info["frames"] >= 2
    assert frames[0].shape == (64, 96, 3) and frames[0].std() > 0  # a picture, not blank
