"""data.timeline.interpolate (the one resampling helper) and interpolate_frame, its one-sample form."""
import numpy as np
import pytest

from motion_synth_node.data.timeline import interpolate, interpolate_frame
from motion_synth_node.skeleton import Skeleton

CHAIN = Skeleton(joint_names=('root', 'a', 'b'), parents=(-1, 0, 1))


def test_linear_between_samples_and_holds_the_ends():
    values = np.array([[0.0, 10.0], [1.0, 20.0], [3.0, 40.0]], dtype=np.float32)    # (T=3, 2)
    times = np.array([0.0, 1.0, 2.0])
    out = interpolate(values, times, [-1.0, 0.0, 0.25, 1.5, 2.0, 5.0])
    np.testing.assert_allclose(out, [[0, 10], [0, 10], [0.25, 12.5], [2, 30], [3, 40], [3, 40]])
    assert out.dtype == np.float32
    assert interpolate(np.arange(3), times, [0.5]).dtype == np.float64     # integers come back as float64


def test_uneven_times_one_sample_and_bad_input():
    values = np.array([[0.0], [1.0], [2.0]])
    np.testing.assert_allclose(interpolate(values, [0.0, 0.1, 1.1], [0.05, 0.6]), [[0.5], [1.5]])
    np.testing.assert_array_equal(interpolate(values[:1], [3.0], [0.0, 9.0]), [[0.0], [0.0]])
    with pytest.raises(ValueError, match='2 times for 3 samples'):
        interpolate(values, [0.0, 1.0], [0.5])


def test_any_trailing_shape_is_interpolated_sample_by_sample():
    rng = np.random.default_rng(0)
    values = rng.normal(size=(5, 4, 3, 3))          # (T, N streams, J, 3)
    times, new_times = np.arange(5.0), np.array([0.3, 2.7, 3.5])
    batched = interpolate(values, times, new_times)
    for stream in range(4):
        np.testing.assert_allclose(batched[:, stream], interpolate(values[:, stream], times, new_times))


def test_with_a_skeleton_bones_keep_their_length():
    # bone a-b turns by 180 degrees between two frames: a linear blend would shrink it to 0 halfway
    first = np.array([[0, 0, 1.0], [0, 0, 1.5], [0.5, 0, 1.5]])
    second = np.array([[0, 0, 1.0], [0, 0, 1.5], [-0.5, 0.0, 1.5 + 1e-3]])
    values = np.stack([first, second])
    plain = interpolate(values, [0.0, 1.0], [0.5])
    kept = interpolate(values, [0.0, 1.0], [0.5], skeleton=CHAIN)
    assert np.linalg.norm(plain[0, 2] - plain[0, 1]) < 0.01
    np.testing.assert_allclose(CHAIN.bone_lengths(kept), [[0.5, 0.5]], atol=1e-6)
    # the same with a stream axis between time and joints
    batched = interpolate(np.stack([values, values], axis=1), [0.0, 1.0], [0.5], skeleton=CHAIN)
    np.testing.assert_allclose(batched[:, 1], kept)


def test_the_constant_velocity_continuation_is_one_frame_on_for_numpy_and_torch():
    import torch

    from motion_synth_node.data.timeline import constant_velocity_next

    frames = np.arange(2 * 3 * 4 * 3, dtype=np.float32).reshape(2, 3, 4, 3) ** 1.5     # (B, T, J, 3)
    expected = frames[:, -1] + (frames[:, -1] - frames[:, -2])
    np.testing.assert_allclose(constant_velocity_next(frames), expected, rtol=1e-6)
    np.testing.assert_allclose(constant_velocity_next(torch.from_numpy(frames)).numpy(), expected, rtol=1e-6)
    np.testing.assert_allclose(constant_velocity_next(frames[0]), expected[0], rtol=1e-6)   # (T, J, 3)


def test_one_frame_sampling_gives_the_numbers_of_interpolate():
    rng = np.random.default_rng(3)
    for frames in (1, 2, 7):
        values = rng.normal(size=(frames, 15, 3)).astype(np.float32)
        for position in (-1.0, 0.0, 0.25, 1.0, frames - 1.5, frames - 1.0, frames - 0.2, frames + 3.0):
            expected = interpolate(values, np.arange(frames), [position])[0]
            sampled = interpolate_frame(values, position)
            assert sampled.dtype == expected.dtype == np.float32
            np.testing.assert_array_equal(sampled, expected)
    np.testing.assert_array_equal(interpolate_frame(np.arange(3), 1.5), 1.5)      # integers -> float64
