"""Canonical frames, normalisation, resampling, windows, mirroring, splits, prepared dataset (real clips)."""
import json

import numpy as np
import pytest
import torch

from motion_synth_node.data import load_clips
from motion_synth_node.data.canonical import canonicalize, heading_frame, mirror, to_local, to_world
from motion_synth_node.data.config import load_data_config
from motion_synth_node.data.normalization import Normalizer
from motion_synth_node.data.prepared import PreparedDataset, check_same_skeleton, prepare_dataset
from motion_synth_node.data.splits import split_clips
from motion_synth_node.data.timeline import repeat_cycles, resample
from motion_synth_node.data.windows import clip_windows
from motion_synth_node.errors import ConfigError, MotionDataError
from motion_synth_node.skeleton import Skeleton

CONFIG = 'config/data/pybullet.yaml'


@pytest.fixture(scope='module')
def clips():
    return {clip.take: clip for clip in load_clips(['pybullet'])}


@pytest.fixture(scope='module')
def dataset():
    return prepare_dataset(CONFIG, progress=False)


def test_heading_frame_and_local_world_round_trip_numpy_and_torch(clips):
    walk = clips['humanoid3d_walk']
    origin, yaw = heading_frame(walk.positions.astype(np.float64), walk.skeleton)
    assert origin.shape == (walk.num_frames, 3) and yaw.shape == (walk.num_frames,)
    assert np.all(origin[:, 2] == 0)
    windows = clip_windows(walk, 60, 5).astype(np.float64)  # (N, 60, J, 3)
    local, origin, yaw = canonicalize(windows, 29, walk.skeleton)
    ref_origin, ref_yaw = heading_frame(local[:, 29], walk.skeleton)
    np.testing.assert_allclose(ref_origin, 0, atol=1e-9)
    np.testing.assert_allclose(ref_yaw, 0, atol=1e-9)
    np.testing.assert_allclose(local[..., 2], windows[..., 2])  # heights kept
    np.testing.assert_allclose(to_world(local, origin, yaw), windows, atol=1e-9)
    tensor = torch.tensor(windows, requires_grad=True)
    t_local, t_origin, t_yaw = canonicalize(tensor, 29, walk.skeleton)
    assert isinstance(t_local, torch.Tensor)
    np.testing.assert_allclose(t_local.detach().numpy(), local, atol=1e-9)
    t_local.square().sum().backward()
    assert tensor.grad is not None and torch.isfinite(tensor.grad).all()
    back = to_world(to_local(tensor, t_origin, t_yaw), t_origin, t_yaw)
    assert torch.allclose(back, tensor, atol=1e-9)


def test_heading_is_zero_without_heading_joints():
    skeleton = Skeleton(['root', 'tip'], [-1, 0])
    pose = np.array([[[1.0, 2.0, 0.5], [1.0, 2.5, 0.5]]])
    origin, yaw = heading_frame(pose, skeleton)
    np.testing.assert_allclose(origin, [[1.0, 2.0, 0.0]])
    np.testing.assert_allclose(yaw, [0.0])


def test_normalise_denormalise_round_trip_within_1e6(dataset):
    train = dataset.split('train').windows
    normalizer = dataset.normalizer
    normalised = normalizer.normalize(train)
    assert abs(normalised.reshape(-1, 15, 3).mean(axis=0)).max() < 1e-3
    np.testing.assert_allclose(normalised.reshape(-1, 15, 3).std(axis=0), 1, atol=1e-2)
    np.testing.assert_allclose(normalizer.denormalize(normalised), train, atol=1e-6)
    tensor = torch.from_numpy(dataset.split('test').windows)
    back = normalizer.denormalize(normalizer.normalize(tensor))
    assert isinstance(back, torch.Tensor) and (back - tensor).abs().max() < 1e-6
    copy = Normalizer.from_dict(json.loads(json.dumps(normalizer.to_dict())))
    np.testing.assert_array_equal(copy.mean, normalizer.mean)
    np.testing.assert_array_equal(copy.std, normalizer.std)
    constant = Normalizer.fit(np.ones((2, 3, 15, 3)))
    assert (constant.std > 0).all()


def test_mirroring_twice_is_identity_and_keeps_heading(dataset, clips):
    skeleton = dataset.skeleton
    windows = dataset.split('train').windows[:50]
    mirrored = mirror(windows, skeleton)
    np.testing.assert_array_equal(mirror(mirrored, skeleton), windows)
    _, yaw = heading_frame(mirrored[:, dataset.seed_frames - 1], skeleton)
    np.testing.assert_allclose(yaw, 0, atol=1e-5)
    left, right = skeleton.index('left_wrist'), skeleton.index('right_wrist')
    np.testing.assert_allclose(mirrored[..., left, :], windows[..., right, :] * [1, -1, 1])
    # mirroring a left turn in the world gives a right turn
    turn = clips['turn_left0']
    _, yaw = heading_frame(mirror(turn.positions, skeleton), skeleton)
    assert np.angle(np.exp(1j * (yaw[-1] - yaw[0]))) < -0.3
    torch_mirror = mirror(torch.from_numpy(windows), skeleton)
    np.testing.assert_allclose(torch_mirror.numpy(), mirrored)


def test_resampling_any_rate_to_30_fps(clips):
    backflip = clips['humanoid3d_backflip']  # 16 fps, cyclic
    assert backflip.fps == 16.0
    at30 = resample(backflip, 30)
    assert at30.fps == 30 and at30.num_frames == round(backflip.duration * 30) + 1
    np.testing.assert_allclose(at30.positions[[0, -1]], backflip.positions[[0, -1]], atol=1e-6)
    kick = clips['humanoid3d_kick']  # 30 fps, not cyclic
    at60 = resample(kick, 60)
    np.testing.assert_allclose(at60.positions[::2], kick.positions[: len(at60.positions[::2])], atol=1e-5)
    np.testing.assert_allclose(resample(at60, 30).positions, kick.positions, atol=1e-5)
    crawl = resample(clips['humanoid3d_crawl'], 30)  # 60 -> 30
    assert crawl.num_frames == 89
    for clip in clips.values():  # bones keep their length (a linear blend of the 16 fps backflip lost 36 %)
        lengths = clip.skeleton.bone_lengths(resample(clip, 30).positions.astype(np.float64))
        reference = clip.skeleton.bone_lengths(clip.positions[0].astype(np.float64))
        assert np.abs(lengths / reference - 1).max() < 1e-3, clip.take


def test_cyclic_clips_continue_into_their_next_cycle(clips):
    walk = clips['0walk_forward']
    long = repeat_cycles(walk, 200)
    assert long.num_frames >= 200 and not long.cyclic
    np.testing.assert_array_equal(long.positions[: walk.num_frames], walk.positions)
    step = np.linalg.norm(np.diff(long.positions[:, 0], axis=0), axis=1)
    assert step.max() < 3 * np.median(step)  # no jump at the seams
    travel = np.linalg.norm(long.positions[-1, 0, :2] - long.positions[0, 0, :2]) / long.duration
    assert 0.5 < travel < 2.0
    turn = repeat_cycles(clips['turn_left0'], 150)
    _, yaw = heading_frame(turn.positions, turn.skeleton)
    assert np.unwrap(yaw)[-1] - yaw[0] > 1.0  # keeps turning left


def test_windows_shapes_stride_and_wrap(clips):
    walk = resample(clips['humanoid3d_walk'], 30)
    assert walk.num_frames == 39 and walk.cyclic
    wrapped = clip_windows(walk, 90, 2)
    assert wrapped.shape == (19, 90, 15, 3)
    assert clip_windows(walk, 90, 2, wrap=False).shape[0] == 0
    kick = clips['humanoid3d_kick']
    assert clip_windows(kick, 90, 1).shape[0] == 0
    padded = clip_windows(kick, 90, 1, pad_short=True)
    assert padded.shape == (1, 90, 15, 3)
    getup = resample(clips['humanoid3d_getup_faceup'], 30)
    assert clip_windows(getup, 60, 10).shape[0] == len(range(0, getup.num_frames - 60 + 1, 10))


def test_prepared_dataset_shapes_labels_and_no_take_leakage(dataset):
    assert dataset.fps == 30 and dataset.seed_frames == 30 and dataset.future_frames == 30
    assert dataset.rollout_windows == 2 and dataset.window_frames == 90
    assert dataset.label_names == sorted(dataset.label_names) and len(dataset.label_names) == 17
    assert dataset.skeleton.num_joints == 15
    takes = dataset.meta['takes']
    seen = {}
    for name in ('train', 'val', 'test'):
        windows = dataset.split(name)
        assert windows.windows.shape[1:] == (90, 15, 3) and windows.windows.dtype == np.float32
        assert windows.labels.dtype == np.int64 and windows.takes.dtype == np.int64
        assert len(windows) > 0
        seen[name] = {takes[i] for i in windows.takes}
        origin, yaw = heading_frame(windows.windows[:, 29], dataset.skeleton)
        np.testing.assert_allclose(origin, 0, atol=1e-5)
        np.testing.assert_allclose(yaw, 0, atol=1e-5)
    assert seen['test'] == {'0walk_forward', 'turn_right1'} and seen['val'] == {'turn_left1'}
    assert not (seen['train'] & seen['test']) and not (seen['train'] & seen['val'])
    assert dataset.split('train').mirrored.mean() == 0.5 and not dataset.split('test').mirrored.any()
    assert set(dataset.split('train').labels.tolist()) == set(range(17))
    train = dataset.split('train').windows
    mean = train.reshape(-1, 15, 3).astype(np.float64).mean(0)
    np.testing.assert_allclose(dataset.normalizer.mean, mean, atol=1e-5)
    with pytest.raises(KeyError, match='train'):
        dataset.split('validation')


def test_a_mirrored_turn_is_labelled_as_the_other_turn(dataset):
    """The mirror image of a left turn turns right: pybullet.yaml maps the turn labels onto each other."""
    from motion_synth_node.data.config import load_data_config

    train, names = dataset.split('train'), dataset.label_names
    _, yaw = heading_frame(train.windows, dataset.skeleton)                          # (N, T)
    turned = np.degrees(np.unwrap(yaw, axis=1)[:, -1] - yaw[:, 0])        # heading change over a window
    for label, sign in (('turn_left', 1.0), ('turn_right', -1.0)):
        rows = train.labels == names.index(label)
        assert rows.sum() > 0 and (sign * turned[rows] > 20.0).mean() > 0.9, label   # all turn its way
    other = {'turn_left': 'turn_right', 'turn_right': 'turn_left'}
    assert load_data_config(CONFIG)['mirror_labels'] == other
    # without the map, the mirrored half of each turn label turns the other way
    plain = prepare_dataset({**load_data_config(CONFIG), 'mirror_labels': {}}, progress=False)
    assert 'labels that name a side keep their label when mirrored: turn_left, turn_right' in \
        ' '.join(plain.meta['split']['notes'])
    rows = plain.split('train').labels == names.index('turn_left')
    assert plain.split('train').mirrored[rows].mean() == 0.5
    with pytest.raises(MotionDataError, match='mirror_labels names labels the data does not have: turn_up'):
        prepare_dataset({**load_data_config(CONFIG), 'mirror_labels': {'turn_left': 'turn_up'}},
                        progress=False)
    with pytest.raises(ConfigError, match='mirror_labels: expected label: label of its mirror image'):
        load_data_config({'mirror_labels': ['turn_left']})


def test_prepared_dataset_save_load_round_trip(dataset, tmp_path):
    dataset.save(tmp_path / 'ds')
    assert sorted(p.name for p in (tmp_path / 'ds').iterdir()) == ['dataset.json', 'dataset.safetensors']
    loaded = PreparedDataset.load(tmp_path / 'ds')
    assert loaded.skeleton == dataset.skeleton and loaded.label_names == dataset.label_names
    for name in ('train', 'val', 'test'):
        a, b = dataset.split(name), loaded.split(name)
        np.testing.assert_array_equal(a.windows, b.windows)
        np.testing.assert_array_equal(a.labels, b.labels)
        np.testing.assert_array_equal(a.takes, b.takes)
        np.testing.assert_array_equal(a.mirrored, b.mirrored)
    np.testing.assert_array_equal(loaded.normalizer.std, dataset.normalizer.std)
    assert loaded.meta['takes'] == dataset.meta['takes']
    (tmp_path / 'ds' / 'dataset.safetensors').write_bytes(b'\x00' * 10)
    with pytest.raises(MotionDataError, match='dataset.safetensors'):
        PreparedDataset.load(tmp_path / 'ds')
    with pytest.raises(MotionDataError, match='dataset.json'):
        PreparedDataset.load(tmp_path / 'missing')


def test_splits_are_deterministic_and_time_cuts_do_not_overlap(clips):
    config = {'split': {'held_out_takes': {'val': [], 'test': []}, 'seed': 3, 'gap_frames': 10},
              'rollout_windows': 1}
    first = split_clips(list(clips.values()), config)
    second = split_clips(list(clips.values()), config)
    assert [[c.take for c in first[n]] for n in first] == [[c.take for c in second[n]] for n in second]
    # labels with two takes: one whole take to test, drawn with the seed
    test_takes = {c.take for c in first['test'] if c.label in ('walk', 'turn_left', 'turn_right')}
    assert len(test_takes) == 3
    # a long single take is cut by time: train | gap | val | gap | test
    getup = clips['humanoid3d_spin']
    long = repeat_cycles(getup, 600)
    long.take, long.cyclic = 'long_spin', False
    parts = split_clips([long], config)
    frames = {name: [c.positions for c in parts[name]] for name in parts}
    assert all(len(frames[name]) == 1 for name in ('train', 'val', 'test'))
    total = sum(len(f[0]) for f in frames.values()) + 2 * 10
    resampled = resample(long, 30)
    assert total == resampled.num_frames
    np.testing.assert_array_equal(frames['test'][0][-1], resampled.positions[-1])
    assert len(frames['val'][0]) >= 60 and len(frames['test'][0]) >= 60


def test_inconsistent_skeletons_and_bad_configs_are_reported(clips, tmp_path):
    walk = clips['humanoid3d_walk']
    small = Skeleton(['pelvis', 'chest', 'head'], [-1, 0, 1])
    other = walk.with_positions(walk.positions[:, :3], skeleton=small, source='/data/other.bvh')
    with pytest.raises(MotionDataError, match='other.bvh: skeleton differs'):
        check_same_skeleton([walk, other])
    with pytest.raises(ConfigError, match='unknown key'):
        load_data_config({'fsp': 30})
    with pytest.raises(ConfigError, match='seed_frames'):
        load_data_config({'seed_frames': 0})
    with pytest.raises(ConfigError, match='both val and test'):
        load_data_config({'split': {'held_out_takes': {'val': ['a'], 'test': ['a']}}})
    with pytest.raises(ConfigError, match="not in the data: \\['walk_typo'\\]"):
        split_clips(list(clips.values()), {'split': {'held_out_takes': {'test': ['walk_typo']}}})
    bad = tmp_path / 'bad.yaml'
    bad.write_text('fps: [')
    with pytest.raises(ConfigError, match='bad.yaml'):
        load_data_config(bad)


def test_root_trajectory_places_canonical_windows_back_in_the_world(clips):
    walk = resample(clips['turn_left0'], 30)
    origin, yaw = walk.root_trajectory()
    assert origin.shape == (walk.num_frames, 3) and yaw.shape == (walk.num_frames,)
    window = walk.positions[:30].astype(np.float64)
    local, _, _ = canonicalize(window, 29, walk.skeleton)
    np.testing.assert_allclose(to_world(local, origin[29], yaw[29]), window, atol=1e-5)


def test_split_seed_matters_and_labels_draw_independently(clips):
    def test_takes(clip_list, seed):
        config = {'split': {'seed': seed}, 'rollout_windows': 1}
        return {c.label: c.take for c in split_clips(clip_list, config)['test']
                if c.label in ('walk', 'turn_left', 'turn_right')}

    everything = list(clips.values())
    draws = [test_takes(everything, seed) for seed in range(6)]
    assert len({tuple(sorted(d.items())) for d in draws}) > 1
    without_walk = [c for c in everything if c.label != 'walk']
    for seed in range(3):
        fewer = test_takes(without_walk, seed)
        assert fewer == {k: v for k, v in draws[seed].items() if k != 'walk'}


def test_shipped_data_configs_parse():
    own = load_data_config('config/data/own_mocap.yaml')
    assert own['sources'] == ['~/mocap'] and own['stride'] == 2 and not own['pad_short']
    default = load_data_config(CONFIG)
    assert default['split']['held_out_takes']['test'] == ['0walk_forward', 'turn_right1']
