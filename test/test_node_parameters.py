"""Every node parameter is in config/motion_synth.yaml (with its declared type) and documented."""
from pathlib import Path

import pytest
import yaml

from motion_synth_node.node_parameters import PARAMETERS, TOPIC_PARAMETERS, parameter_problem, streams_problem

REPO = Path(__file__).resolve().parents[1]


def config_parameters():
    data = yaml.safe_load((REPO / 'config' / 'motion_synth.yaml').read_text())
    return data['/**']['ros__parameters']


def test_the_config_file_sets_exactly_the_declared_parameters_with_their_types():
    config = config_parameters()
    assert set(config) == set(PARAMETERS)
    for name, (default, _) in PARAMETERS.items():
        assert type(config[name]) is type(default), f'{name}: {config[name]!r} vs declared {default!r}'
    for name, topic in TOPIC_PARAMETERS.items():
        assert config[name] == topic and not topic.startswith('/'), 'topics stay relative'


def test_every_parameter_has_a_description_and_is_documented():
    docs = (REPO / 'docs' / 'node.md').read_text()
    for name, (_, descriptor) in PARAMETERS.items():
        assert descriptor.description, name
        if name not in TOPIC_PARAMETERS:
            assert f'`{name}`' in docs, f'docs/node.md does not document {name}'
    for topic in TOPIC_PARAMETERS.values():
        assert f'`{topic}`' in docs


@pytest.mark.parametrize(('streams', 'ok'), [
    ([''], True), (['alice', 'bob_2'], True), ([], False), (['a', 'a'], False), (['1x'], False),
    (['a/b'], False), (['', 'b'], False)])
def test_stream_names_are_validated(streams, ok):
    assert (streams_problem(streams) is None) == ok


class _Horizon:
    fps, future_frames = 30.0, 30


@pytest.mark.parametrize(('name', 'value', 'problem'), [
    ('device', 'cuda:1', None), ('device', 'gpu', 'is not cpu, cuda, cuda:N or mps'),
    ('seed_qos_reliability', 'reliable', None), ('seed_qos_reliability', 'lossy', 'is not best_effort'),
    ('planning', 'played', None), ('planning', 'eager', 'is not receding or played'),
    ('frame_id', '', 'must not be empty'), ('pose_array_topic', '', 'topic names must not be empty'),
    ('streams', ['a', 'a'], 'must be unique'),
    ('label', 'run', None), ('label', 'fly', "unknown label 'fly'; valid labels: run, walk"),
    ('label', '', None),
    ('horizon_s', 1.0, None), ('horizon_s', 2.0, 'outside the model horizon'), ('horizon_s', 0.01, 'outside'),
    ('fps', 1000.0, None)])                                    # ranges are rclpy's, from the descriptors
def test_values_the_node_cannot_use_are_refused_with_the_reason(name, value, problem):
    found = parameter_problem(name, value, label_names=['run', 'walk'], predictor=_Horizon())
    assert found is None if problem is None else problem in found


def test_label_and_horizon_wait_for_a_model():
    assert parameter_problem('label', 'fly') is None and parameter_problem('horizon_s', 99.0) is None
