"""Synthesizer and Playback (ROS-free): seed buffer, control, roll-out, batching, frames."""
import numpy as np
import pytest

from motion_synth_node.playback import Playback
from motion_synth_node.predictor import MotionPredictor, ZeroVelocityPredictor
from motion_synth_node.seed_buffer import InputRejected, SeedBuffer
from motion_synth_node.skeleton import Skeleton
from motion_synth_node.synthesizer import (
    SOURCE_FEEDBACK,
    SOURCE_INPUT,
    SOURCE_STORED,
    Synthesizer,
)

SKELETON = Skeleton(['root', 'spine', 'head', 'left_hip', 'right_hip'], [-1, 0, 1, 0, 0],
                    mirror_pairs=[(3, 4)], heading_joints=(3, 4))
LABELS = ['run', 'walk']
SPEED = {'run': 3.0, 'walk': 1.0}   # m/s along x, what LabelSpeedPredictor does per label
FPS = 30.0
T = 30


def pose(x=0.0, y=0.0):
    """(J, 3) standing pose with the root at (x, y, 1)."""
    base = np.array([[0, 0, 1.0], [0, 0, 1.3], [0, 0, 1.6], [0, 0.1, 1.0], [0, -0.1, 1.0]], np.float32)
    return base + np.array([x, y, 0], np.float32)


def walk_window(start_x=0.0, speed=1.0, frames=T):
    """(frames, J, 3) walking forward at ``speed`` from ``start_x``."""
    return np.stack([pose(start_x + speed * i / FPS) for i in range(frames)])


class LabelSpeedPredictor(MotionPredictor):
    """Deterministic test model: translate the last seed frame along x at the control's speed."""

    name = 'label_speed'

    def __init__(self):
        super().__init__(SKELETON, LABELS, FPS, T, T,
                         seed_windows={'walk': walk_window(speed=1.0), 'run': walk_window(-2.0, 3.0)})
        self.calls = []

    def predict(self, seed, control, generator=None):
        seed, control = self.check_inputs(seed, control)
        self.calls.append((seed.copy(), control.copy()))
        speed = control @ np.array([SPEED[label] for label in self.label_names], np.float32)   # (B,)
        steps = np.arange(1, self.future_frames + 1, dtype=np.float32) / self.fps                # (T_f,)
        offset = np.zeros((seed.shape[0], self.future_frames, 1, 3), np.float32)
        offset[..., 0] = (speed[:, None] * steps[None, :])[..., None]
        return seed[:, -1:] + offset


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def make(**kwargs):
    kwargs.setdefault('motion_matching', False)      # the bare network; the guards have their own tests
    clock = FakeClock()
    predictor = LabelSpeedPredictor()
    return Synthesizer(predictor, clock=clock, default_label='walk', **kwargs), predictor, clock


def root_speed(frames):
    """Mean root speed (m/s) along x of (..., H, J, 3) frames."""
    return float(np.mean(np.diff(frames[..., 0, 0], axis=-1)) * FPS)


def test_a_label_set_before_the_first_horizon_starts_from_its_own_stored_seed():
    synth, predictor, _ = make()
    synth.set_label('run')                                   # as the node does on configure with label:=run
    first = synth.next_horizon()
    assert first.sources == (SOURCE_STORED,)
    np.testing.assert_allclose(first.seeds[0], predictor.seed_windows['run'])
    synth.set_label('walk')                                  # once started, a switch keeps the roll-out
    assert synth.next_horizon().sources == (SOURCE_FEEDBACK,)
    synth, predictor, _ = make()
    synth.set_control(np.array([0.8, 0.2], np.float32))     # LABELS: run, walk; a blend, mostly run
    np.testing.assert_allclose(synth.next_horizon().seeds[0], predictor.seed_windows['run'])


def test_starts_from_the_stored_seed_then_feeds_back_continuously():
    synth, predictor, _ = make()
    first = synth.next_horizon()
    assert first.sources == (SOURCE_STORED,)
    np.testing.assert_allclose(first.seeds[0], predictor.seed_windows['walk'])
    assert first.frames.shape == (1, T, SKELETON.num_joints, 3)
    second = synth.next_horizon()
    assert second.sources == (SOURCE_FEEDBACK,)
    # the second seed is the end of the first output, and the motion continues without a jump
    np.testing.assert_allclose(second.seeds[0, -1], first.frames[0, -1])
    step = second.frames[0, 0, 0, 0] - first.frames[0, -1, 0, 0]
    assert step == pytest.approx(1.0 / FPS, abs=1e-5)
    assert root_speed(np.concatenate([first.frames, second.frames], axis=1)) == pytest.approx(1.0, rel=1e-4)


def test_fresh_real_input_seeds_the_next_horizon_in_its_own_frame():
    synth, predictor, clock = make()
    synth.next_horizon()
    real = walk_window(start_x=5.0, speed=0.5)          # somewhere else in the world
    for index, frame in enumerate(real):
        synth.push_seed(frame, stamp=10.0 + index / FPS)
    horizon = synth.next_horizon()
    assert horizon.sources == (SOURCE_INPUT,)
    np.testing.assert_allclose(horizon.seeds[0], real, atol=1e-5)
    # output continues from the latest real frame, in the seed's frame
    assert horizon.frames[0, 0, 0, 0] == pytest.approx(real[-1, 0, 0] + 1.0 / FPS, abs=1e-5)


def test_stale_input_falls_back_to_own_output_so_motion_continues():
    synth, _, clock = make(seed_timeout_s=0.5)
    for index, frame in enumerate(walk_window(start_x=5.0)):
        synth.push_seed(frame, stamp=index / FPS)
    assert synth.seed_is_fresh()
    from_input = synth.next_horizon()
    clock.now += 0.6
    assert not synth.seed_is_fresh()
    continued = synth.next_horizon()
    assert continued.sources == (SOURCE_FEEDBACK,)
    np.testing.assert_allclose(continued.seeds[0, -1], from_input.frames[0, -1])
    assert continued.frames[0, -1, 0, 0] > from_input.frames[0, -1, 0, 0]   # still moving


def test_seed_window_is_resampled_by_stamp():
    synth, _, _ = make()
    for index in range(70):                              # 60 Hz input, x = t, more than a window
        synth.push_seed(pose(x=index / 60.0), stamp=index / 60.0)
    horizon = synth.next_horizon()
    assert horizon.sources == (SOURCE_INPUT,)
    latest = 69 / 60.0
    expected_x = latest - (T - 1 - np.arange(T)) / FPS
    np.testing.assert_allclose(horizon.seeds[0, :, 0, 0], expected_x, atol=1e-5)


def test_a_partial_window_of_real_input_does_not_seed():
    synth, predictor, clock = make()
    real = walk_window(start_x=5.0)
    for index, frame in enumerate(real[:10]):            # a third of a second of input
        synth.push_seed(frame, stamp=index / FPS)
    assert synth.seed_is_fresh() and not synth.seed_is_ready()
    first = synth.next_horizon(play_at=clock.now + 0.3)
    assert first.sources == (SOURCE_STORED,)             # not a mostly frozen window of the input
    np.testing.assert_allclose(first.seeds[0], predictor.seed_windows['walk'])
    assert first.skipped == (0,)
    for index in range(10, T - 1):                       # one frame short of a window
        synth.push_seed(real[index], stamp=index / FPS)
    second = synth.next_horizon()
    assert second.sources == (SOURCE_FEEDBACK,)
    np.testing.assert_allclose(second.seeds[0, -1], first.frames[0, -1])   # rolls out on its own output
    synth.push_seed(real[T - 1], stamp=(T - 1) / FPS)    # a whole window of real input: it seeds
    assert synth.seed_is_ready()
    third = synth.next_horizon()
    assert third.sources == (SOURCE_INPUT,)
    np.testing.assert_allclose(third.seeds[0], real, atol=1e-5)


def test_after_a_restart_the_input_seeds_again_only_with_a_whole_new_window():
    synth, _, clock = make(seed_timeout_s=0.5)
    for index, frame in enumerate(walk_window(start_x=0.0)):
        synth.push_seed(frame, stamp=index / FPS)
    assert synth.next_horizon().sources == (SOURCE_INPUT,)
    later = walk_window(start_x=2.0)
    for index, frame in enumerate(later[:15]):           # after a 1 s gap: a new track, half a window
        synth.push_seed(frame, stamp=2.0 + index / FPS)
    assert synth.seed_restarts() == 1 and synth.seed_is_fresh()
    assert synth.next_horizon().sources == (SOURCE_FEEDBACK,)
    for index, frame in enumerate(later[15:], start=15):
        synth.push_seed(frame, stamp=2.0 + index / FPS)
    horizon = synth.next_horizon()
    assert horizon.sources == (SOURCE_INPUT,)
    np.testing.assert_allclose(horizon.seeds[0], later, atol=1e-5)


def test_a_short_buffer_holds_its_oldest_frame():
    buffer = SeedBuffer(SKELETON.num_joints, span_s=1.1, gap_reset_s=0.5)
    buffer.push(pose(1.0), stamp=0.0, received=0.0)
    np.testing.assert_allclose(buffer.window(T, FPS), np.repeat(pose(1.0)[None], T, axis=0))
    buffer.push(pose(2.0), stamp=0.1, received=0.1)
    window = buffer.window(T, FPS)
    assert window[0, 0, 0] == pytest.approx(1.0) and window[-1, 0, 0] == pytest.approx(2.0)


def test_a_gap_in_the_input_restarts_the_buffer():
    buffer = SeedBuffer(SKELETON.num_joints, span_s=1.1, gap_reset_s=0.5)
    for index in range(10):
        buffer.push(pose(0.0), stamp=index / FPS, received=0.0)
    buffer.push(pose(3.0), stamp=5.0, received=5.0)
    assert len(buffer) == 1
    assert np.allclose(buffer.window(T, FPS)[:, 0, 0], 3.0)


def test_a_far_future_stamp_or_a_restarted_clock_does_not_lock_the_input_out():
    buffer = SeedBuffer(SKELETON.num_joints, span_s=1.1, gap_reset_s=0.5)
    for index in range(10):
        buffer.push(pose(0.0), stamp=100.0 + index / FPS, received=0.0)
    buffer.push(pose(0.0), stamp=2.0 ** 31, received=0.0)            # one bogus stamp: a gap forward
    assert buffer.restarts == 1
    for received in (0.1, 0.4):                                      # the real clock: refused at first,
        with pytest.raises(InputRejected, match='not after the previous'):   # as stale frames are
            buffer.push(pose(1.0), stamp=100.4 + received, received=received)
    buffer.push(pose(1.0), stamp=100.7, received=0.7)                # ... a new track after gap_reset_s
    assert len(buffer) == 1 and buffer.restarts == 2 and buffer.latest_stamp == 100.7
    buffer.push(pose(1.0), stamp=10.0, received=60.0)                # a publisher restarted at 10 s
    assert buffer.latest_stamp == 10.0 and buffer.restarts == 3


def test_input_too_dense_for_the_buffer_never_seeds_a_half_frozen_window():
    buffer = SeedBuffer(SKELETON.num_joints, span_s=(T + 1) / FPS, gap_reset_s=0.5)   # 512 frames kept
    for index in range(1200):                                         # 1.2 s at 1000 Hz
        buffer.push(pose(index / 1000.0), stamp=index / 1000.0, received=index / 1000.0)
    assert not buffer.covers(T, FPS)                                  # the 512 kept span 0.51 s
    for index in range(600):                                          # 500 Hz: 512 frames span 1.02 s
        buffer.push(pose(0.0), stamp=2.0 + index / 500.0, received=2.0)
    assert buffer.covers(T, FPS) and buffer.restarts == 1           # the 0.8 s gap


def test_buffer_keeps_about_one_second():
    buffer = SeedBuffer(SKELETON.num_joints, span_s=(T + 1) / FPS, gap_reset_s=0.5)
    for index in range(300):
        buffer.push(pose(index / FPS), stamp=index / FPS, received=index / FPS)
    assert T <= len(buffer) <= T + 3


@pytest.mark.parametrize(('frame', 'stamp', 'reason'), [
    (np.zeros((4, 3)), 1.0, 'joint_count'),
    (np.zeros((5, 2)), 1.0, 'joint_count'),
    (np.zeros((0, 3)), 1.0, 'empty'),
    (np.full((5, 3), np.nan), 1.0, 'not_finite'),
    (np.full((5, 3), np.inf), 1.0, 'not_finite'),
    (np.full((5, 3), 1e6), 1.0, 'out_of_range'),
    (pose(), 0.5, 'stamp_backwards'),
    (pose(), 1.0, 'stamp_backwards'),
    (pose(), float('nan'), 'bad_stamp'),
    ('not a pose', 2.0, 'not_numeric'),
])
def test_bad_seed_frames_are_rejected_with_a_reason(frame, stamp, reason):
    synth, _, _ = make()
    for index in range(T):                               # a whole window of good frames, the last at 1 s
        synth.push_seed(pose(), stamp=1.0 - (T - 1 - index) / FPS)
    with pytest.raises(InputRejected) as caught:
        synth.push_seed(frame, stamp=stamp)
    assert caught.value.reason == reason
    assert str(caught.value)
    horizon = synth.next_horizon()
    assert horizon.sources == (SOURCE_INPUT,)
    assert horizon.seeds[0, -1] == pytest.approx(pose())   # the good frames are still there


def test_label_change_takes_effect_at_the_next_horizon():
    synth, _, _ = make()
    assert root_speed(synth.next_horizon().frames) == pytest.approx(1.0, rel=1e-4)
    synth.set_label('run')
    assert synth.label() == 'run'
    np.testing.assert_array_equal(synth.control(), [1.0, 0.0])
    assert root_speed(synth.next_horizon().frames) == pytest.approx(3.0, rel=1e-4)


def test_unknown_label_is_rejected_listing_valid_ones():
    synth, _, _ = make()
    with pytest.raises(InputRejected, match='valid labels: run, walk') as caught:
        synth.set_label('moonwalk')
    assert caught.value.reason == 'unknown_label'
    assert synth.label() == 'walk'


def test_soft_control_vector_blends_and_is_validated():
    synth, _, _ = make()
    synth.set_control([1.0, 3.0])                      # 25 % run, 75 % walk -> 1.5 m/s
    np.testing.assert_allclose(synth.control(), [0.25, 0.75])
    assert synth.label() is None
    assert root_speed(synth.next_horizon().frames) == pytest.approx(1.5, rel=1e-4)
    synth.set_control([0.0, 2.0])
    assert synth.label() == 'walk'
    for bad in ([1.0], [1.0, 2.0, 3.0], [-1.0, 2.0], [0.0, 0.0], [np.nan, 1.0], 'x'):
        with pytest.raises(InputRejected) as caught:
            synth.set_control(bad)
        assert caught.value.reason == 'bad_control'
    np.testing.assert_allclose(synth.control(), [0.0, 1.0])


def test_streams_share_one_batched_predict_call_and_stay_independent():
    synth, predictor, _ = make(num_streams=3)
    synth.set_label('run', stream=2)
    real = walk_window(start_x=-4.0)
    for index, frame in enumerate(real):
        synth.push_seed(frame, stamp=index / FPS, stream=1)
    horizon = synth.next_horizon()
    assert len(predictor.calls) == 1
    assert predictor.calls[0][0].shape == (3, T, SKELETON.num_joints, 3)
    assert horizon.frames.shape == (3, T, SKELETON.num_joints, 3)
    assert horizon.sources == (SOURCE_STORED, SOURCE_INPUT, SOURCE_STORED)
    assert horizon.labels == ('walk', 'walk', 'run')
    assert root_speed(horizon.frames[0]) == pytest.approx(1.0, rel=1e-4)
    assert root_speed(horizon.frames[2]) == pytest.approx(3.0, rel=1e-4)
    assert horizon.frames[1, 0, 0, 0] == pytest.approx(real[-1, 0, 0] + 1 / FPS, abs=1e-5)
    with pytest.raises(IndexError):
        synth.push_seed(pose(), stamp=1.0, stream=3)


def test_shorter_horizon_feeds_back_only_the_frames_it_used():
    synth, _, _ = make(horizon_frames=10)
    first = synth.next_horizon()
    second = synth.next_horizon()
    assert first.frames.shape[1] == 10
    np.testing.assert_allclose(second.seeds[0, -1], first.frames[0, -1])
    np.testing.assert_allclose(second.seeds[0, -11], first.seeds[0, -1])
    assert synth.horizon_s == pytest.approx(10 / FPS)
    with pytest.raises(ValueError, match='horizon_frames'):
        make(horizon_frames=31)


def test_reset_returns_to_the_stored_seed_of_the_current_label():
    synth, predictor, _ = make()
    synth.next_horizon()
    synth.set_label('run')
    synth.reset()
    horizon = synth.next_horizon()
    assert horizon.sources == (SOURCE_STORED,)
    np.testing.assert_allclose(horizon.seeds[0], predictor.seed_windows['run'])


def test_zero_velocity_predictor_runs_end_to_end():
    window = walk_window()
    predictor = ZeroVelocityPredictor(SKELETON, LABELS, FPS, T, T, seed_windows={'walk': window})
    synth = Synthesizer(predictor)
    assert synth.default_label == 'walk'                 # walk where the model has it
    other = ZeroVelocityPredictor(SKELETON, LABELS, FPS, T, T, seed_windows={'run': window})
    assert Synthesizer(other).default_label == 'run'     # else the first label with a stored window
    horizon = synth.next_horizon()
    assert np.allclose(horizon.frames[0], window[-1])


def test_needs_a_stored_seed_window():
    predictor = ZeroVelocityPredictor(SKELETON, LABELS, FPS, T, T)
    with pytest.raises(ValueError, match='no stored seed windows'):
        Synthesizer(predictor)


def test_playback_at_the_model_rate_plays_every_frame_in_order():
    playback = Playback(model_fps=30, output_fps=30)
    assert playback.next_frame() is None
    horizon = walk_window()[None]                        # (1, 30, J, 3)
    playback.append(horizon)
    assert playback.remaining_s == pytest.approx(1.0)
    frames = [playback.next_frame() for _ in range(30)]
    np.testing.assert_allclose(np.stack(frames, axis=1), horizon)
    assert playback.remaining_s == 0.0
    assert playback.underruns == 0


def test_playback_interpolates_to_a_higher_rate():
    playback = Playback(model_fps=30, output_fps=60)
    playback.append(walk_window()[None])
    frames = np.stack([playback.next_frame() for _ in range(59)], axis=1)
    assert root_speed(frames) == pytest.approx(0.5, rel=1e-4)    # half the model step per output frame
    assert frames[0, 1, 0, 0] == pytest.approx(0.5 / FPS)


def test_playback_underrun_holds_the_last_frame_and_resumes_in_order():
    playback = Playback(model_fps=30, output_fps=30)
    window = walk_window(frames=60)
    playback.append(window[None, :30])
    for _ in range(30):
        playback.next_frame()
    held = playback.next_frame()
    assert playback.underruns == 1
    np.testing.assert_allclose(held[0], window[29])
    playback.append(window[None, 30:])
    np.testing.assert_allclose(playback.next_frame()[0], window[30])
    assert playback.frames_out == 32


def test_playback_skip_jumps_over_frames_whose_time_has_passed():
    playback = Playback(model_fps=30, output_fps=60)            # 2 output frames per model frame
    window = walk_window(frames=60)
    playback.append(window[None, :30])
    for _ in range(4):
        playback.next_frame()                                   # model frames 0 .. 1.5
    playback.skip(10)                                           # 5 model frames
    np.testing.assert_allclose(playback.next_frame()[0], window[7])
    playback.skip(1000)                                         # past the end: the last frame is held
    np.testing.assert_allclose(playback.next_frame()[0], window[29])
    assert playback.underruns == 1
    playback.append(window[None, 30:])                          # the next horizon goes on in order
    np.testing.assert_allclose(playback.next_frame()[0], window[29] * 0.5 + window[30] * 0.5, atol=1e-6)


def test_a_jump_in_the_input_starts_a_new_seed_track():
    synth, _, _ = make()
    for index, frame in enumerate(walk_window(start_x=0.0)):
        synth.push_seed(frame, stamp=index / FPS)
    assert synth.seed_restarts() == 0
    teleported = walk_window(start_x=40.0)
    for index, frame in enumerate(teleported[:5]):        # 40 m in one frame: a new track
        synth.push_seed(frame, stamp=(T + index) / FPS)
    assert synth.seed_restarts() == 1
    assert synth.next_horizon().sources == (SOURCE_STORED,)   # 5 frames of the new track do not seed
    for index, frame in enumerate(teleported[5:], start=5):
        synth.push_seed(frame, stamp=(T + index) / FPS)
    horizon = synth.next_horizon()
    assert horizon.sources == (SOURCE_INPUT,)
    window = horizon.seeds[0]
    assert window[:, 0, 0].min() >= 40.0 - 1e-5          # nothing of the old track is interpolated in
    np.testing.assert_allclose(window, teleported, atol=1e-5)


def test_a_small_mismatch_at_the_start_of_an_input_horizon_is_eased_in():
    synth, _, _ = make(blend_frames=6)
    previous = synth.next_horizon().frames[0]              # feedback output ends at x = x_end
    x_end = previous[-1, 0, 0]
    real = walk_window(start_x=x_end - 0.2 - 29 / FPS)       # real input ends 0.2 m behind the output
    for index, frame in enumerate(real):
        synth.push_seed(frame, stamp=50.0 + index / FPS)
    frames = synth.next_horizon().frames[0]
    steps = np.diff(np.concatenate([previous[-1:, 0, 0], frames[:, 0, 0]]))
    assert steps[0] == pytest.approx(1.0 / FPS, abs=1e-5)    # no jump where the horizons meet
    raw_first = real[-1, 0, 0] + 1.0 / FPS
    assert frames[6:, 0, 0] == pytest.approx(raw_first + np.arange(6, 30) / FPS, abs=1e-5)  # the model's
    assert np.all(np.abs(steps) < 0.2)


def test_a_large_mismatch_is_a_real_jump_and_not_blended():
    synth, _, _ = make(blend_frames=6, max_blend_m=0.5)
    synth.next_horizon()
    real = walk_window(start_x=10.0)
    for index, frame in enumerate(real):
        synth.push_seed(frame, stamp=50.0 + index / FPS)
    frames = synth.next_horizon().frames[0]
    assert frames[0, 0, 0] == pytest.approx(real[-1, 0, 0] + 1.0 / FPS, abs=1e-5)


def test_latency_compensation_skips_the_predicted_past_of_an_input_horizon():
    synth, _, clock = make(horizon_frames=20)
    real = walk_window(start_x=0.0)                         # 1 m/s
    for index, frame in enumerate(real):
        synth.push_seed(frame, stamp=index / FPS, received=clock.now)
    horizon = synth.next_horizon(play_at=clock.now + 0.3)  # shown 0.3 s after the last input arrived
    assert horizon.skipped == (8,)
    assert horizon.frames[0, 0, 0, 0] == pytest.approx(real[-1, 0, 0] + 9 / FPS, abs=1e-5)
    assert horizon.frames.shape[1] == 20
    late = synth.next_horizon(play_at=clock.now + 5.0)     # at most the T_f - H spare frames
    assert late.skipped == (10,)
    synth.reset()
    clock.now += 10.0                                       # stale input: feedback is never skipped
    assert synth.next_horizon(play_at=clock.now + 0.3).skipped == (0,)


# -- receding horizon ---------------------------------------------------------------------------------
def test_replan_uses_each_new_seed_once_padding_a_young_track_with_recent_output():
    synth, predictor, clock = make()
    synth.next_horizon()                                    # start-up horizon from the stored seed
    assert synth.replan() is None                           # no input yet
    synth.push_seed(pose(20.0, 3.0), stamp=1.0)             # one frame of a new track, far away
    horizon = synth.replan()
    assert horizon.streams == (0,) and horizon.sources == (SOURCE_INPUT,)
    seed = horizon.seeds[0]
    np.testing.assert_allclose(seed[-1], pose(20.0, 3.0))  # the window ends on the new input ...
    # ... and before it, the synthesizer's recent output moved to end there: same motion, no jump
    np.testing.assert_allclose(np.diff(seed[:, 0, 0]), 1.0 / FPS, atol=1e-5)
    np.testing.assert_allclose(seed[:, 0, 1], 3.0, atol=1e-6)
    assert horizon.frames[0, 0, 0, 0] == pytest.approx(20.0 + 1.0 / FPS, abs=1e-5)
    assert synth.replan() is None                           # that seed is used
    clock.now += 1.0 / FPS
    synth.push_seed(pose(20.0 + 1.0 / FPS, 3.0), stamp=1.0 + 1.0 / FPS)
    assert synth.has_new_input()
    again = synth.replan()
    np.testing.assert_allclose(again.seeds[0, -2:, 0, 0], [20.0, 20.0 + 1.0 / FPS], atol=1e-5)
    clock.now += 1.0                                        # stale input: nothing to re-plan
    synth.push_seed(pose(21.0, 3.0), stamp=1.1)
    clock.now += 1.0
    assert synth.replan() is None


def test_replan_compensates_latency_and_batches_only_streams_with_new_input():
    synth, predictor, clock = make(num_streams=3)
    synth.next_horizon()
    for index, frame in enumerate(walk_window(start_x=0.0)):
        synth.push_seed(frame, stamp=index / FPS, stream=1, received=clock.now)
    calls = len(predictor.calls)
    horizon = synth.replan(play_at=clock.now + 0.1)        # shown 0.1 s after the seed arrived
    assert len(predictor.calls) == calls + 1 and predictor.calls[-1][0].shape[0] == 1
    assert horizon.streams == (1,) and horizon.skipped == (2,)
    assert horizon.frames.shape[1] == T - 2
    assert horizon.frames[0, 0, 0, 0] == pytest.approx((T - 1) / FPS + 3 / FPS, abs=1e-5)
    # the next played horizon of that stream continues where the re-planned one ends
    follow = synth.next_horizon(now=clock.now + 5.0)
    assert follow.sources[1] == SOURCE_FEEDBACK
    assert follow.seeds[1, -1, 0, 0] == pytest.approx(horizon.frames[0, -1, 0, 0], abs=1e-5)


def test_playback_replace_blends_into_the_new_frames():
    playback = Playback(model_fps=30, output_fps=30)
    playback.append(walk_window(start_x=0.0)[None])        # x = 0, 1/30, ...
    first = np.array([playback.next_frame()[0, 0, 0] for _ in range(10)])
    np.testing.assert_allclose(first, np.arange(10) / FPS, atol=1e-6)
    new = walk_window(start_x=1.0)[None]                   # a 1 m step, blended over 3 frames
    assert playback.replace(new, [0], blend_frames=3) == 10
    played = np.array([playback.next_frame()[0, 0, 0] for _ in range(6)])
    old = np.arange(10, 16) / FPS
    target = 1.0 + np.arange(6) / FPS
    np.testing.assert_allclose(played[:3], old[:3] + np.array([0.25, 0.5, 0.75]) * (target[:3] - old[:3]),
                               atol=1e-6)
    np.testing.assert_allclose(played[3:], target[3:], atol=1e-6)
    assert playback.remaining_s == pytest.approx((T - 6) / FPS)
    assert playback.replace(walk_window(start_x=50.0)[None], [0], blend_frames=3, max_blend_m=2.0) == 16
    assert playback.next_frame()[0, 0, 0] == pytest.approx(50.0)   # a real jump is not blended


@pytest.mark.parametrize('output_fps', [15.0, 60.0, 90.0])
def test_playback_replace_with_the_motion_already_playing_changes_nothing_at_any_output_rate(output_fps):
    """The cross-fade reads the old motion at the new frames' model times, whatever the output rate."""
    playback = Playback(model_fps=30, output_fps=output_fps)
    walk = walk_window(start_x=0.0)                          # x = k / 30 at model frame k
    playback.append(walk[None])
    for _ in range(7):
        playback.next_frame()
    position = 7 * 30.0 / output_fps                          # model frames played
    start = int(np.ceil(position))
    shift = position - start                                 # the next output frame, between model frames
    again = (walk_window(start_x=0.0)[start:] + np.array([shift / FPS, 0, 0], np.float32))[None]
    playback.replace(again, [0], blend_frames=9)
    played = np.array([playback.next_frame()[0, 0, 0] for _ in range(8)])
    expected = (position + np.arange(8) * 30.0 / output_fps) / FPS
    np.testing.assert_allclose(played, expected, atol=1e-5)


def test_playback_streams_have_their_own_timelines():
    playback = Playback(model_fps=30, output_fps=30)
    playback.append(np.stack([walk_window(0.0), walk_window(10.0)]))
    playback.next_frame()
    playback.replace(walk_window(20.0, frames=5)[None], [1])
    frame = playback.next_frame()
    assert frame[0, 0, 0] == pytest.approx(1.0 / FPS) and frame[1, 0, 0] == pytest.approx(20.0)
    assert playback.remaining_s == pytest.approx(4.0 / FPS)     # the stream with the least left
    starts = playback.append(np.stack([walk_window(30.0), walk_window(40.0)]))
    assert starts == [2 + 28, 2 + 4]


def test_seeds_and_labels_from_another_thread_during_generation_keep_every_horizon_consistent():
    # the node's subscriptions push seeds and switch labels on their thread while the generation thread
    # runs next_horizon: each horizon uses one label (its speed exactly), no call fails or sees a torn state
    import threading
    import time

    synth, predictor, clock = make()
    stop, started, errors = threading.Event(), threading.Event(), []

    def feed():
        k = 0
        try:
            while not stop.is_set():
                synth.set_label(LABELS[k % 2])
                synth.push_seed(pose(), stamp=clock.now + k / FPS, received=clock.now)
                k += 1
                started.set()
        except Exception as error:  # noqa: BLE001 - reported below
            errors.append(error)

    thread = threading.Thread(target=feed)
    thread.start()
    assert started.wait(10.0)
    horizons = []
    try:
        for _ in range(200):
            horizons.append(synth.next_horizon())
            time.sleep(0.001)                   # the feeder runs between horizons, not only inside them
    finally:
        stop.set()
        thread.join(5.0)
    assert not errors, errors
    for horizon in horizons:
        label = horizon.labels[0]
        assert label in LABELS and np.all(np.isfinite(horizon.frames))
        np.testing.assert_allclose(horizon.controls[0], synth._label_control(label))
        settled = horizon.frames[0, synth.blend_frames:]                   # after any easing-in
        assert root_speed(settled) == pytest.approx(SPEED[label], rel=1e-3)      # one label's motion
    assert {horizon.labels[0] for horizon in horizons} == set(LABELS)
