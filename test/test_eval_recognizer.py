"""The independent action recogniser: trained on real pybullet motion, saved without pickle."""
import numpy as np
import pytest
import torch

from motion_synth_node.data.prepared import prepare_dataset
from motion_synth_node.errors import CheckpointError
from motion_synth_node.evaluation.recognizer import ActionRecognizer, RecognizerConfig, train_recognizer


@pytest.fixture(scope='module')
def trained():
    torch.set_num_threads(1)
    dataset = prepare_dataset('config/data/pybullet.yaml', progress=False)
    train = dataset.split('train')
    recognizer = train_recognizer(train.windows, train.labels, dataset.skeleton, dataset.label_names,
                                  RecognizerConfig(steps=100, ensemble=2), progress=False)
    return dataset, recognizer


def test_it_learns_the_training_actions_and_calls_a_frozen_pose_still(trained):
    dataset, recognizer = trained
    train = dataset.split('train')
    rng = np.random.default_rng(0)
    rows = rng.choice(len(train.windows), 300, replace=False)
    crops = train.windows[rows, 20:50]
    accuracy = recognizer.accuracy(crops, train.labels[rows])
    assert accuracy > 0.6, accuracy  # 17 labels: chance is 0.06
    frozen = np.repeat(train.windows[rows[:100], 29:30], 30, axis=1)
    assert np.mean(recognizer.predict(frozen) == recognizer.still_index) > 0.8


def test_it_is_invariant_to_where_the_body_stands_and_faces(trained):
    dataset, recognizer = trained
    windows = dataset.split('test').windows[:8, :30]
    angle = 2.0
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    moved = (windows @ rotation.T + np.array([5.0, -3.0, 0.0])).astype(np.float32)
    np.testing.assert_allclose(recognizer.logits(moved), recognizer.logits(windows), atol=1e-3)


def test_predict_sequence_slides_over_long_motion(trained):
    dataset, recognizer = trained
    motion = dataset.split('test').windows[:3]  # (3, 90, J, 3)
    labels = recognizer.predict_sequence(motion, stride=10)
    assert labels.shape == (3, 7)  # windows ending at frames 29, 39, ..., 89
    np.testing.assert_array_equal(labels[:, 0], recognizer.predict(motion[:, :30]))
    with pytest.raises(ValueError, match='shorter than a window'):
        recognizer.predict_sequence(motion[:, :10])


def test_save_load_round_trip_and_bad_files(trained, tmp_path):
    dataset, recognizer = trained
    path = recognizer.save(tmp_path / 'rec.safetensors')
    loaded = ActionRecognizer.load(path)
    windows = dataset.split('test').windows[:4, :30]
    np.testing.assert_array_equal(loaded.logits(windows), recognizer.logits(windows))
    assert loaded.label_names == recognizer.label_names and loaded.config == recognizer.config
    with pytest.raises(CheckpointError, match='no such recognizer file'):
        ActionRecognizer.load(tmp_path / 'nope.safetensors')
    truncated = tmp_path / 'truncated.safetensors'
    truncated.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(CheckpointError, match='unreadable recognizer file'):
        ActionRecognizer.load(truncated)
    with pytest.raises(ValueError, match=r'windows must be \(B, 30, 15, 3\)'):
        recognizer.predict(windows[:, :20])
