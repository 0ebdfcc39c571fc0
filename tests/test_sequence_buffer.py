"""SequenceReplayBuffer: window contents, masks, episode and env-slot boundaries, wrap-around, timeouts."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_ocean.common.recurrent.buffers import SequenceReplayBuffer

OBS_SPACE = spaces.Box(-1e9, 1e9, shape=(3,), dtype=np.float32)
ACT_SPACE = spaces.Discrete(4)


def code(env: int, episode: int, step: int) -> np.ndarray:
    """Observation that names its env slot, episode and step; never all zero (step is offset by 1)."""
    return np.array([env, episode, step + 1], dtype=np.float32)


def fill(
    buffer: SequenceReplayBuffer, episode_lengths: list[list[int]], n_steps: int, timeouts: bool = False
):
    """Add ``n_steps`` steps per env; env e runs episodes of the lengths in ``episode_lengths[e]`` in turn.

    Returns the stored codes per (index, env) for the checks: obs[t, e], next_obs[t, e].
    """
    n_envs = buffer.n_envs
    episode = [0] * n_envs
    step = [0] * n_envs
    history = []
    for _ in range(n_steps):
        obs = np.stack([code(e, episode[e], step[e]) for e in range(n_envs)])
        dones = np.zeros(n_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(n_envs)]
        next_obs = np.empty_like(obs)
        for e in range(n_envs):
            length = episode_lengths[e][episode[e] % len(episode_lengths[e])]
            if step[e] + 1 == length:
                dones[e] = True
                # The terminal observation is the would-be next step of the same episode.
                next_obs[e] = code(e, episode[e], step[e] + 1)
                if timeouts:
                    infos[e]["TimeLimit.truncated"] = True
            else:
                next_obs[e] = code(e, episode[e], step[e] + 1)
        actions = np.arange(n_envs) % 4
        buffer.add(obs, next_obs, actions, rewards := np.ones(n_envs, dtype=np.float32), dones, infos)
        del rewards
        history.append(obs)
        for e in range(n_envs):
            if dones[e]:
                episode[e] += 1
                step[e] = 0
            else:
                step[e] += 1
    return np.stack(history)


def expected_window(env: int, episode: int, step: int, length: int) -> tuple[np.ndarray, int]:
    """Right-aligned expected window of L + 1 slots ending at o_{step+1}, and the online length."""
    n_valid = min(step + 1, length)
    window = np.zeros((length + 1, 3), dtype=np.float32)
    for k in range(n_valid):
        window[length - n_valid + k] = code(env, episode, step - n_valid + 1 + k)
    window[length] = code(env, episode, step + 1)
    return window, n_valid


def test_windows_cut_at_episode_starts_and_last_slot_is_next_obs():
    length = 5
    buffer = SequenceReplayBuffer(100, OBS_SPACE, ACT_SPACE, device="cpu", window_length=length)
    fill(buffer, [[3, 7, 2]], 40)
    for index in range(40):
        obs = buffer.observations[index, 0]
        episode, step = int(obs[1]), int(obs[2]) - 1
        sample = buffer.get_windows(np.array([index]), np.array([0]))
        window, n_valid = expected_window(0, episode, step, length)
        np.testing.assert_array_equal(sample.observations[0].numpy(), window)
        assert sample.lengths.tolist() == [n_valid]
        assert sample.next_lengths.tolist() == [min(n_valid + 1, length)]
        # The masked slots are exactly zero: nothing from the previous episode leaks in.
        assert not sample.observations[0, : length - n_valid].any()


def test_windows_never_cross_env_slots():
    length = 6
    buffer = SequenceReplayBuffer(3 * 50, OBS_SPACE, ACT_SPACE, device="cpu", n_envs=3, window_length=length)
    fill(buffer, [[4], [9, 2], [5, 11]], 50)
    rng = np.random.default_rng(0)
    batch_inds = rng.integers(0, 50, size=200)
    env_inds = rng.integers(0, 3, size=200)
    sample = buffer.get_windows(batch_inds, env_inds)
    obs = sample.observations.numpy()
    for b in range(200):
        stored = buffer.observations[batch_inds[b], env_inds[b]]
        window, n_valid = expected_window(int(env_inds[b]), int(stored[1]), int(stored[2]) - 1, length)
        np.testing.assert_array_equal(obs[b], window)
        assert sample.lengths[b] == n_valid
    # Actions, rewards and dones belong to the sampled transition.
    np.testing.assert_array_equal(sample.actions.numpy()[:, 0], env_inds % 4)
    assert (
        sample.actions.shape == (200, 1)
        and sample.rewards.shape == (200, 1)
        and sample.dones.shape == (200, 1)
    )


def test_wrap_around_never_reads_overwritten_steps():
    """A full circular buffer: windows near the write head never reach steps already overwritten."""
    length = 6
    capacity = 10
    buffer = SequenceReplayBuffer(capacity, OBS_SPACE, ACT_SPACE, device="cpu", window_length=length)
    fill(buffer, [[1000]], 27)  # one long episode; steps 17..26 are stored, pos = 7
    assert buffer.full and buffer.pos == 7
    oldest_step = 27 - capacity  # step 17 sits at index 7 (the write head)
    for index in range(capacity):
        sample = buffer.get_windows(np.array([index]), np.array([0]))
        obs = sample.observations[0].numpy()
        steps = obs[:length][obs[:length, 2] > 0, 2] - 1
        assert steps.min() >= oldest_step, f"index {index} read an overwritten step"
        # Contiguous and ending at the sampled step: no jump across the write head.
        np.testing.assert_array_equal(np.diff(steps), np.ones(len(steps) - 1))
        assert steps[-1] == buffer.observations[index, 0, 2] - 1
    # Random sampling redraws transitions whose windows would reach overwritten data: every sampled
    # window is complete (L steps of a long episode).
    np.random.seed(0)  # noqa: NPY002 (the buffer draws from the global generator, as SB3's)
    sample = buffer.sample(500)
    assert (sample.lengths.numpy() == length).all()


def test_tiny_buffer_cuts_windows_at_the_oldest_step():
    length = 8
    with pytest.warns(UserWarning, match="shorter than a window"):
        buffer = SequenceReplayBuffer(5, OBS_SPACE, ACT_SPACE, device="cpu", window_length=length)
    fill(buffer, [[1000]], 12)  # stored steps 7..11
    np.random.seed(1)  # noqa: NPY002
    sample = buffer.sample(64)
    obs = sample.observations.numpy()
    for b in range(64):
        n_valid = int(sample.lengths[b])
        steps = obs[b, length - n_valid : length, 2] - 1
        assert steps.min() >= 7
        assert not obs[b, : length - n_valid].any()


def test_terminations_and_timeouts_are_kept_apart():
    length = 4
    for timeouts, expected_done in ((False, 1.0), (True, 0.0)):
        buffer = SequenceReplayBuffer(50, OBS_SPACE, ACT_SPACE, device="cpu", window_length=length)
        fill(buffer, [[5]], 20, timeouts=timeouts)
        last_steps = np.flatnonzero(buffer.dones[:20, 0])
        assert last_steps.tolist() == [4, 9, 14, 19]
        sample = buffer.get_windows(last_steps, np.zeros(4, dtype=int))
        assert sample.dones.flatten().tolist() == [expected_done] * 4
        # The terminal observation is the target window's last slot, whichever way the episode ended.
        np.testing.assert_array_equal(sample.observations[:, -1, 2].numpy(), [6, 6, 6, 6])
        mid = buffer.get_windows(np.array([2]), np.array([0]))
        assert mid.dones.item() == 0.0


def test_begin_episodes_cuts_windows():
    length = 5
    buffer = SequenceReplayBuffer(50, OBS_SPACE, ACT_SPACE, device="cpu", window_length=length)
    fill(buffer, [[1000]], 6)
    buffer.begin_episodes()
    fill(buffer, [[1000]], 3)
    assert buffer.episode_steps[:9, 0].tolist() == [0, 1, 2, 3, 4, 5, 0, 1, 2]
    sample = buffer.get_windows(np.array([7]), np.array([0]))
    assert sample.lengths.item() == 2


def test_dict_observations():
    length = 4
    space = spaces.Dict({"vec": OBS_SPACE, "image": spaces.Box(0, 255, shape=(1, 2, 2), dtype=np.uint8)})
    buffer = SequenceReplayBuffer(40, space, ACT_SPACE, device="cpu", window_length=length)
    for step in range(12):
        episode, within = divmod(step, 3)
        obs = {
            "vec": code(0, episode, within)[None],
            "image": np.full((1, 1, 2, 2), step + 1, dtype=np.uint8),
        }
        nxt = {"vec": code(0, episode, within + 1)[None], "image": np.full((1, 1, 2, 2), 100, dtype=np.uint8)}
        buffer.add(obs, nxt, np.array([1]), np.array([0.5]), np.array([within == 2]), [{}])
    sample = buffer.get_windows(np.array([7]), np.array([0]))  # episode 2, step 1
    window, n_valid = expected_window(0, 2, 1, length)
    np.testing.assert_array_equal(sample.observations["vec"][0].numpy(), window)
    image = sample.observations["image"][0, :, 0, 0, 0].numpy()
    np.testing.assert_array_equal(image, [0, 0, 7, 8, 100])
    assert sample.observations["image"].dtype == th.uint8
    assert n_valid == sample.lengths.item() == 2


def test_normalised_padding_is_zero():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_vec_env("CartPole-v1", n_envs=1))
    venv.obs_rms.mean = np.full(4, 3.0)
    length = 5
    space = spaces.Box(-1e9, 1e9, shape=(4,), dtype=np.float32)
    buffer = SequenceReplayBuffer(20, space, ACT_SPACE, device="cpu", window_length=length)
    for step in range(3):
        obs = np.full((1, 4), step + 10.0, dtype=np.float32)
        buffer.add(obs, obs + 1, np.array([0]), np.array([1.0]), np.array([False]), [{}])
    sample = buffer.get_windows(np.array([1]), np.array([0]), env=venv)
    assert not sample.observations[0, :3].any()
    assert (sample.observations[0, 3:] != 0).all()
    venv.close()


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"window_length": 0}, "window_length"),
        ({"optimize_memory_usage": True}, "optimize_memory_usage"),
        ({"n_envs": 0}, "n_envs"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SequenceReplayBuffer(100, OBS_SPACE, ACT_SPACE, device="cpu", **kwargs)


def test_empty_buffer_cannot_be_sampled():
    buffer = SequenceReplayBuffer(100, OBS_SPACE, ACT_SPACE, device="cpu")
    with pytest.raises(ValueError, match="empty"):
        buffer.sample(4)


def test_inference_only_buffer_is_silent_and_accepts_fewer_steps_than_env_slots():
    import warnings

    box = spaces.Box(-1.0, 1.0, (3,), np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # What SB3's load(..., buffer_size=1) builds for a model saved on a 5-vessel fleet VecEnv.
        buffer = SequenceReplayBuffer(1, box, spaces.Discrete(7), device="cpu", n_envs=5, window_length=21)
    assert buffer.buffer_size == 1 and buffer.n_envs == 5
