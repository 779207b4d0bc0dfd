"""Motion-matching database and the synthesizer's run-time guards: real pybullet clips, the shipped model."""
import numpy as np
import pytest

from motion_synth_node.checkpoint import (
    default_checkpoint_path,
    load_predictor,
    read_container,
    save_checkpoint,
)
from motion_synth_node.data import load_clips, pybullet_clip_paths
from motion_synth_node.data.canonical import heading_frame
from motion_synth_node.evaluation.realism import limb_speed
from motion_synth_node.motion_matching import MotionDatabase, _features
from motion_synth_node.pose_match import align_to, canonical_poses
from motion_synth_node.synthesizer import (
    ANCHOR_DRIFT,
    ANCHOR_SWITCH,
    SOURCE_FEEDBACK,
    SOURCE_MATCHED,
    SOURCE_REAL,
    Synthesizer,
    stream_generator,
)


@pytest.fixture(scope='module')
def shipped():
    return load_predictor()


@pytest.fixture(scope='module')
def database():
    clips = load_clips(pybullet_clip_paths())
    labels = sorted({clip.label for clip in clips})
    return MotionDatabase.from_clips(clips, labels, 30.0, 30, 30)


def test_every_real_frame_of_a_label_is_found_as_its_own_nearest(database):
    for label in ('walk', 'run', 'kick', 'getup_faceup'):
        for index in database._candidates[label][::7]:
            match = database.nearest(label, database.frames[index - 1:index + 1])
            assert match.distance_m < 1e-6
            np.testing.assert_allclose(canonical_poses(database.frames[match.index], database.skeleton),
                                       canonical_poses(database.frames[index], database.skeleton), atol=1e-5)


def test_a_window_is_placed_on_the_root_and_heading_of_the_current_pose(database):
    index = int(database._candidates['run'][5])
    onto = database.frames[int(database._candidates['walk'][3])].copy()
    onto[:, :2] += np.array([5.0, -3.0], np.float32)                    # somewhere else in the world
    window = database.window(index, onto, future=30)
    assert window.shape == (60, database.skeleton.num_joints, 3)
    origin, yaw = heading_frame(window[29], database.skeleton)
    target_origin, target_yaw = heading_frame(onto, database.skeleton)
    np.testing.assert_allclose(origin, target_origin, atol=1e-5)
    assert np.cos(yaw - target_yaw) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(window[:, :, 2], database.frames[index - 29:index + 31, :, 2], atol=1e-5)
    # the window is the real motion moved rigidly: distances between frames are kept
    real = database.frames[index - 29:index + 31]
    np.testing.assert_allclose(np.linalg.norm(np.diff(window, axis=0), axis=-1),
                               np.linalg.norm(np.diff(real, axis=0), axis=-1), atol=1e-5)


def test_real_playback_wraps_inside_real_frames_without_a_jump(database):
    for label in ('walk', 'kick', 'getup_faceup'):
        row = database.segments[database.segments[:, 0] == database.label_names.index(label)][0]
        first, stop, cycle = int(row[2]), int(row[3]), int(row[5])
        one_shot = stop - first < cycle
        fade = min(30, cycle // 3) if one_shot else 0        # a one-shot's second copy fades in this long
        assert one_shot == (label == 'kick')                 # a get-up is a back-and-forth cycle
        index = int(database._candidates[label][0])
        for _ in range(20):
            index = database.advance(index, 30)
            assert first <= index < first + cycle + fade
            database.window(index, database.frames[index], future=30)        # a whole horizon follows
        # frame by frame: the wrap lands on the same pose (canonical: ground position and heading
        # aside), where a one-shot's cross-fade from its last pose back to its first is played whole
        poses = canonical_poses(database.frames, database.skeleton)
        real_step = np.linalg.norm(np.diff(poses[first:first + cycle], axis=0), axis=-1).max()
        index, wraps = first, 0
        for _ in range(3 * cycle):
            later = database.advance(index, 1)
            if later != index + 1:
                wraps += 1
                assert later == index + 1 - cycle
                assert np.linalg.norm(poses[later] - poses[index], axis=-1).max() <= real_step + 1e-4, label
            index = later
        assert wraps >= 2


@pytest.mark.parametrize('frames', [30, 39])
def test_a_short_one_shot_plays_on_without_a_jump_where_its_second_performance_ends(frames):
    """A one-shot shorter than a horizon and a fade: the frames after its looped copy hold where it ends."""
    walk = next(clip for clip in load_clips(pybullet_clip_paths()) if clip.label == 'walk')
    short = walk.with_positions(walk.positions[:frames], cyclic=False)
    database = MotionDatabase.from_clips([short], ['walk'], 30.0, 30, 30)
    real_step = np.linalg.norm(np.diff(walk.positions, axis=0), axis=-1).max()
    index = int(database._candidates['walk'][0])
    for _ in range(12):
        window = database.window(index, database.frames[index], future=30)
        assert np.linalg.norm(np.diff(window, axis=0), axis=-1).max() <= 2 * real_step, frames
        index = database.advance(index, 30)
    row = database.segments.copy()
    row[:, 4] = row[:, 3] + 29                  # a frame short of a horizon after the last candidate
    with pytest.raises(ValueError, match='segments are inconsistent'):
        MotionDatabase(database.frames[:row[0, 4]], row, ['walk'], database.skeleton, 30.0, 30, 30)


def test_a_get_up_loops_back_and_forth_on_its_own_poses_and_kick_starts_over(database):
    for label in ('getup_faceup', 'getup_facedown'):
        row = database.segments[database.segments[:, 0] == database.label_names.index(label)][0]
        _, start, first, stop, _, cycle = (int(value) for value in row)
        assert stop - first == cycle                          # every phase is a candidate: a cycle
        clip = database.frames[start:start + cycle // 2 + 1]  # the clip forwards (held to 90 frames) ...
        back = database.frames[start + cycle // 2:start + cycle + 1]
        np.testing.assert_allclose(back, clip[::-1], atol=1e-5)           # ... and backwards, in place
        assert clip[0, 0, 2] < 0.3 < 0.7 < clip[-1, 0, 2]                 # from the floor up, and down
        index, heights = first, []
        for _ in range(2 * cycle):                                        # playback stays on these poses
            index = database.advance(index, 1)
            assert first <= index < first + cycle
            same_phase = start + (index - start) % cycle                # the next cycle is the same, in place
            np.testing.assert_allclose(database.frames[index], database.frames[same_phase], atol=1e-5)
            heights.append(database.frames[index, 0, 2])
        real = database.frames[database.real_frames(label)]
        assert np.median(heights) == pytest.approx(np.median(real[:, 0, 2]))
        assert np.median(heights) == pytest.approx(np.median(clip[:, 0, 2]), abs=0.02)
    kick = database.segments[database.segments[:, 0] == database.label_names.index('kick')][0]
    assert kick[3] - kick[2] < kick[5]                        # kick ends near its start pose: starts over


def test_the_database_travels_in_the_checkpoint_and_the_shipped_model_has_one(shipped, tmp_path):
    db = shipped.motion_db
    assert db is not None and set(db.label_names) == set(shipped.label_names)
    assert all(db.has_label(label) for label in shipped.label_names)
    assert db.frames.nbytes < 1_000_000                                 # a few hundred KB
    tensors, meta = read_container(default_checkpoint_path())
    assert meta['motion_db']['frames'] == len(db.frames)
    path = save_checkpoint(tmp_path / 'model.safetensors', kind='gan', network=shipped.network,
                           network_config=meta['network_config'], skeleton=shipped.skeleton,
                           normalizer=shipped.normalizer, label_names=shipped.label_names, fps=shipped.fps,
                           seed_frames=shipped.seed_frames, future_frames=shipped.future_frames,
                           seed_windows=shipped.seed_windows, motion_db=db)
    again = load_predictor(path).motion_db
    np.testing.assert_array_equal(again.frames, db.frames)
    np.testing.assert_array_equal(again.segments, db.segments)
    without = save_checkpoint(tmp_path / 'bare.safetensors', kind='gan', network=shipped.network,
                              network_config=meta['network_config'], skeleton=shipped.skeleton,
                              normalizer=shipped.normalizer, label_names=shipped.label_names, fps=shipped.fps,
                              seed_frames=shipped.seed_frames, future_frames=shipped.future_frames,
                              seed_windows=shipped.seed_windows)
    assert load_predictor(without).motion_db is None
    assert not Synthesizer(load_predictor(without)).guards_active


def _roll(predictor, label, start, horizons, **options):
    synth = Synthesizer(predictor, default_label=start, random_seed=0, clock=lambda: 0.0, **options)
    out = []
    if start != label:
        out.append(synth.next_horizon(now=0.0))
        synth.set_label(label)
    out += [synth.next_horizon(now=0.0) for _ in range(horizons)]
    return out, synth


def test_a_switch_seeds_from_the_nearest_real_window_of_the_new_label(shipped):
    db = shipped.motion_db
    (walk, first_run, *_), synth = _roll(shipped, 'run', 'walk', 2)
    assert first_run.anchors[0] == ANCHOR_SWITCH and first_run.sources[0] in (SOURCE_MATCHED, SOURCE_REAL)
    assert db.pose_distance('run', first_run.seeds[0]).max() < 1e-4       # the seed is real running
    # root position and heading carry on from where the walk ended
    origin, yaw = heading_frame(first_run.seeds[0, -1], shipped.skeleton)
    end_origin, end_yaw = heading_frame(walk.frames[0, -1], shipped.skeleton)
    np.testing.assert_allclose(origin, end_origin, atol=1e-4)
    assert np.cos(yaw - end_yaw) == pytest.approx(1.0, abs=1e-5)
    # the first frame continues the walk's last step (the seam keeps its speed)
    expected = 2 * walk.frames[0, -1] - walk.frames[0, -2]
    np.testing.assert_allclose(first_run.frames[0, 0], expected, atol=1e-4)
    assert synth.anchor_counts()[ANCHOR_SWITCH] == 1


def test_guards_keep_run_on_real_poses_where_the_bare_network_drifts(shipped):
    db = shipped.motion_db
    bare, _ = _roll(shipped, 'run', 'run', 8, motion_matching=False)
    guarded, synth = _roll(shipped, 'run', 'run', 8)
    assert all(horizon.sources[0] == SOURCE_FEEDBACK for horizon in bare[1:])

    def quantities(horizons):
        motion = np.concatenate([horizon.frames[0] for horizon in horizons[4:]])
        return (float(np.median(db.pose_distance('run', motion))),
                float(np.median(motion[:, 0, 2])) / db.pelvis_height['run'])

    bare_pose, bare_height = quantities(bare)
    pose, height = quantities(guarded)
    # the bare network drifts from real run poses (the paper-form model of the issue also sank to 0.47
    # of the pelvis height; the turn-prior default keeps the height but not the poses: 145 mm here)
    assert bare_pose > 0.1
    assert pose < 0.07 and 0.9 < height < 1.1
    assert synth.anchor_counts()[ANCHOR_DRIFT] >= 1


def test_guards_act_on_each_stream_alone(shipped):
    """Two skeletons in one batch: a switch and the drift guard of one stream leave the other as it was."""
    db = shipped.motion_db
    synth = Synthesizer(shipped, num_streams=2, default_label='walk', random_seed=0, clock=lambda: 0.0)
    synth.next_horizon(now=0.0)
    synth.set_label('run', stream=1)
    horizons = [synth.next_horizon(now=0.0) for _ in range(8)]
    assert horizons[0].anchors[1] == ANCHOR_SWITCH and horizons[0].anchors[0] != ANCHOR_SWITCH
    assert list(horizons[0].labels) == ['walk', 'run']
    assert synth.anchor_counts(0)[ANCHOR_SWITCH] == 0 and synth.anchor_counts(1)[ANCHOR_SWITCH] == 1
    for stream, label in ((0, 'walk'), (1, 'run')):
        motion = np.concatenate([horizon.frames[stream] for horizon in horizons[3:]])
        assert np.median(db.pose_distance(label, motion)) < 0.07, label
        assert 0.9 < np.median(motion[:, 0, 2]) / db.pelvis_height[label] < 1.1, label
    # stream 0 plays on as when stream 1 does not switch: judged, seeded and drawn alike (each stream
    # draws the network's noise from its own generator)
    unswitched = Synthesizer(shipped, num_streams=2, default_label='walk', random_seed=0, clock=lambda: 0.0)
    unswitched.next_horizon(now=0.0)
    same = [unswitched.next_horizon(now=0.0) for _ in range(8)]
    assert same[0].anchors[1] != ANCHOR_SWITCH
    for alone, beside in zip(same, horizons, strict=True):
        assert (alone.sources[0], alone.anchors[0]) == (beside.sources[0], beside.anchors[0])
        np.testing.assert_allclose(alone.seeds[0], beside.seeds[0], atol=1e-5)
        np.testing.assert_allclose(alone.frames[0], beside.frames[0], atol=1e-5)


def test_each_stream_draws_its_own_noise(shipped):
    """A stream's bare roll-out is the same alone and beside another stream, and differs between streams."""
    def rollout(streams):
        synth = Synthesizer(shipped, num_streams=streams, default_label='walk', random_seed=5,
                            clock=lambda: 0.0, motion_matching=False)
        return np.stack([synth.next_horizon(now=0.0).frames for _ in range(3)])     # (3, N, H, J, 3)

    alone, beside = rollout(1), rollout(3)
    np.testing.assert_allclose(beside[:, 0], alone[:, 0], atol=1e-5)
    assert np.abs(beside[:, 1] - beside[:, 0]).max() > 1e-4      # same seed window, other noise
    generators = [stream_generator(5, stream) for stream in range(3)]
    seed = np.repeat(alone[:1, 0, -shipped.seed_frames:], 3, axis=0)
    walk = np.eye(shipped.num_labels, dtype=np.float32)[[shipped.label_names.index('walk')]]
    controls = np.repeat(walk, 3, axis=0)
    rows = shipped.predict(seed, controls, generator=generators)
    for stream in range(3):                  # row by row, each from a fresh generator of its stream
        one = shipped.predict(seed[:1], walk, generator=[stream_generator(5, stream)])
        np.testing.assert_allclose(rows[stream], one[0], atol=1e-5)
    with pytest.raises(ValueError, match='2 generators for a batch of 3'):
        shipped.predict(seed, controls, generator=generators[:2])
    # any int seeds (bag eval --random-seed -1 too), and differently from its neighbours
    draws = [stream_generator(seed, 0).initial_seed() for seed in (-1, 0, 1, 2**40)]
    assert len(set(draws)) == 4
    Synthesizer(shipped, random_seed=-1).next_horizon(now=0.0)
    keyed = Synthesizer(shipped, num_streams=2, default_label='walk', random_seed=5, clock=lambda: 0.0,
                        motion_matching=False, stream_keys=[2, 0])      # stream 1 draws as stream 0 did
    np.testing.assert_allclose(keyed.next_horizon(now=0.0).frames[1], alone[0, 0], atol=1e-5)
    with pytest.raises(ValueError, match='stream_keys must be 2 non-negative ints'):
        Synthesizer(shipped, num_streams=2, random_seed=0, stream_keys=[5])


def test_a_start_from_another_labels_stored_window_is_a_switch(shipped):
    """The first horizon from a stored window of another label is guarded as a switch."""
    import copy

    db = shipped.motion_db
    synth = Synthesizer(shipped, default_label='walk', random_seed=0, clock=lambda: 0.0)
    synth.set_label('run')
    synth.reset(seed_label='walk')                        # run, from walk's stored window
    first = synth.next_horizon(now=0.0)
    assert first.anchors[0] == ANCHOR_SWITCH and first.sources[0] in (SOURCE_MATCHED, SOURCE_REAL)
    assert synth.anchor_counts()[ANCHOR_SWITCH] == 1
    plain = Synthesizer(shipped, default_label='run', random_seed=0, clock=lambda: 0.0)
    assert plain.next_horizon(now=0.0).anchors[0] is None  # its own label's window: no switch
    blended = Synthesizer(shipped, default_label='walk', random_seed=0, clock=lambda: 0.0)
    weights = np.zeros(shipped.num_labels, np.float32)
    weights[shipped.label_names.index('run')], weights[shipped.label_names.index('walk')] = 0.75, 0.25
    blended.set_control(weights)
    blended.reset()                                        # a blend restarts from its heaviest label's window
    first = blended.next_horizon(now=0.0)
    assert first.anchors[0] is None
    np.testing.assert_allclose(first.seeds[0], shipped.seed_windows['run'], atol=1e-6)
    # a label without a stored window starts from another label's: switched onto its own real motion
    without_run = copy.copy(shipped)
    without_run.seed_windows = {k: v for k, v in shipped.seed_windows.items() if k != 'run'}
    synth = Synthesizer(without_run, default_label='run', random_seed=0, clock=lambda: 0.0)
    horizons = [synth.next_horizon(now=0.0) for _ in range(4)]
    assert horizons[0].anchors[0] == ANCHOR_SWITCH
    motion = np.concatenate([horizon.frames[0] for horizon in horizons])
    assert np.median(db.pose_distance('run', motion)) < 0.06
    unguarded = Synthesizer(without_run, default_label='run', random_seed=0, clock=lambda: 0.0,
                            motion_matching=False)
    bare = np.concatenate([unguarded.next_horizon(now=0.0).frames[0] for _ in range(4)])
    assert np.median(db.pose_distance('run', bare)) > 0.06


def test_a_blend_is_guarded_as_its_heaviest_label(shipped):
    # the network was trained on one-hot labels: a blend of 0.75 run + 0.25 walk, unguarded, drifts away
    # from real motion of both; guarded, the switch and the drift checks aim at real run motion
    db = shipped.motion_db
    weights = np.zeros(shipped.num_labels, np.float32)
    weights[shipped.label_names.index('run')], weights[shipped.label_names.index('walk')] = 0.75, 0.25
    rolls = {}
    for guards in (False, True):
        synth = Synthesizer(shipped, default_label='walk', random_seed=0, clock=lambda: 0.0,
                            motion_matching=guards)
        synth.next_horizon(now=0.0)
        synth.set_control(weights)
        assert synth.label() is None                                     # reported as a blend
        rolls[guards] = [synth.next_horizon(now=0.0) for _ in range(8)], synth
    (bare, _), (guarded, synth) = rolls[False], rolls[True]
    assert guarded[0].anchors[0] == ANCHOR_SWITCH and guarded[0].labels[0] is None
    np.testing.assert_allclose(guarded[0].controls[0], weights)          # the network gets the blend
    late = np.concatenate([horizon.frames[0] for horizon in guarded[4:]])
    bare_late = np.concatenate([horizon.frames[0] for horizon in bare[4:]])
    assert np.median(db.pose_distance('run', late)) < 0.06
    assert np.median(db.pose_distance('run', bare_late)) > 0.1
    assert synth.anchor_counts()[ANCHOR_SWITCH] == 1


def test_each_guard_can_be_switched_off_alone(shipped):
    # match_on_switch off: a switch continues from the own output (the drift guard may still act)
    (_, first_run, *_), synth = _roll(shipped, 'run', 'walk', 1, match_on_switch=False)
    assert first_run.anchors[0] != ANCHOR_SWITCH and synth.anchor_counts()[ANCHOR_SWITCH] == 0
    # real_fallback off: drifted horizons are predicted again from a real window, never real frames
    horizons, synth = _roll(shipped, 'run', 'run', 8, real_fallback=False)
    assert SOURCE_REAL not in {horizon.sources[0] for horizon in horizons}
    assert synth.anchor_counts()[SOURCE_REAL] == 0 and synth.anchor_counts()[ANCHOR_DRIFT] >= 1
    guarded, synth = _roll(shipped, 'run', 'run', 8)                     # with it, real playback happens
    assert synth.anchor_counts()[SOURCE_REAL] >= 1


def test_bare_path_is_the_network_alone(shipped):
    horizons, synth = _roll(shipped, 'walk', 'walk', 3, motion_matching=False)
    assert not synth.guards_active
    generator = [stream_generator(0, 0)]
    seed = horizons[0].seeds
    for horizon in horizons:
        np.testing.assert_allclose(horizon.seeds, seed, atol=1e-5)
        expected = shipped.predict(seed, horizon.controls, generator=generator)
        np.testing.assert_allclose(horizon.frames, expected, atol=1e-4)
        seed = horizon.frames


def test_guarded_seams_keep_the_speed_of_real_motion(shipped):
    db = shipped.motion_db
    for label in ('walk', 'turn_left', 'run'):
        horizons, _ = _roll(shipped, label, label, 6)
        real = db.real_frames(label)
        real_step = np.linalg.norm(db.frames[real] - db.frames[real - 1], axis=-1).mean()
        seams = [np.linalg.norm(b.frames[0, 0] - a.frames[0, -1], axis=-1).mean() / real_step
                 for a, b in zip(horizons[:-1], horizons[1:], strict=True)]
        assert 0.8 <= np.median(seams) <= 1.2, (label, seams)
        motion = np.concatenate([horizon.frames[0] for horizon in horizons[3:]])
        real_speed = np.mean([limb_speed(db.frames[[i - 1, i]], db.fps) for i in real])
        assert 0.8 <= limb_speed(motion, db.fps) / real_speed <= 1.2, label


def test_real_playback_plays_on_across_seams_frame_for_frame(shipped):
    """Once a stream plays real motion, the next horizon is the next real frames: no easing at the seam."""
    db = shipped.motion_db
    horizons, synth = _roll(shipped, 'kick', 'kick', 6)           # the network drifts: kick plays real frames
    playing = [k for k in range(1, len(horizons)) if horizons[k - 1].sources[0] == SOURCE_REAL
               and horizons[k].sources[0] == SOURCE_REAL and horizons[k].anchors[0] != ANCHOR_SWITCH]
    assert len(playing) >= 3
    row = db.segments[db.segments[:, 0] == db.label_names.index('kick')][0]
    stored = np.arange(row[1] + db.seed_frames - 1, row[4] - db.future_frames)       # every stored kick frame
    for k in playing:
        before, after = horizons[k - 1].frames[0], horizons[k].frames[0]
        # some stored frame, placed on the last played pose, continues into exactly this horizon
        onto = np.repeat(before[None, -1], len(stored), axis=0)
        real = db.windows(stored, onto, db.future_frames)[:, db.seed_frames:db.seed_frames + len(after)]
        error = np.abs(real - after[None]).max(axis=(1, 2, 3))
        assert error.min() < 1e-4, (k, error.min())


def test_guard_options_are_checked(shipped):
    with pytest.raises(ValueError, match='max_pose_distance_m'):
        Synthesizer(shipped, max_pose_distance_m=-1)
    with pytest.raises(ValueError, match='speed_tolerance'):
        Synthesizer(shipped, speed_tolerance=-1)


def test_batched_queries_give_the_numbers_of_one_at_a_time(database):
    rng = np.random.default_rng(0)
    for label in ('walk', 'kick', 'getup_faceup'):
        picks = rng.choice(database._candidates['run'], 5)
        recent = np.stack([database.frames[index - 1:index + 1] for index in picks])      # other motion
        recent[:, :, :, :2] += rng.normal(size=(5, 1, 1, 2)).astype(np.float32)          # elsewhere
        indices = database.nearest_indices(label, recent)
        assert [database.nearest(label, motion).index for motion in recent] == list(indices)
        query = _features(recent, database.skeleton, database.fps)                    # brute force, per row
        for row, index in enumerate(indices):
            cost = ((database._features[label] - query[row]) ** 2).sum(-1)
            assert index == database._candidates[label][np.argmin(cost)]
        windows = database.windows(indices, recent[:, -1], future=10)
        assert windows.shape == (5, 40, database.skeleton.num_joints, 3)
        for row, index in enumerate(indices):        # each the real frames moved rigidly onto its pose
            real = database.frames[index - 29:index + 11]
            np.testing.assert_allclose(windows[row], align_to(real, 29, recent[row, -1], database.skeleton),
                                       atol=1e-5)
