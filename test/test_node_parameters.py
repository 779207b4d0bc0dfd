"""Every node parameter is in config/motion_synth.yaml (with its declared type) and documented."""
from pathlib import Path

import pytest
import yaml

from motion_synth_node.node import PARAMETERS, TOPIC_PARAMETERS, _streams_problem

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
    assert (_streams_problem(streams) is None) == ok
