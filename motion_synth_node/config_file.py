"""Reading YAML config files and ``--set KEY=VALUE`` overrides, with errors a user can act on."""
import math
from pathlib import Path

from motion_synth_node.errors import ConfigError


def is_integer(value) -> bool:
    """Whether a YAML/JSON value is an integer (true and false are not)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value) -> bool:
    """Whether a YAML/JSON value is a finite number (true and false are not)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def read_yaml_mapping(path, what: str = 'options') -> dict:
    """Return the mapping in YAML file ``path`` (empty file -> {}); ConfigError names the file and problem."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as error:
        raise ConfigError(f'{path}: cannot read: {error}') from None
    except yaml.YAMLError as error:
        raise ConfigError(f'{path}: not valid YAML: {error}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping of {what}')
    return data


def parse_override(text: str, example: str = 'training.steps=100') -> tuple[list[str], object]:
    """Parse ``--set`` text ``key.sub=value`` (value in YAML syntax) into (['key', 'sub'], value)."""
    import yaml

    key, sep, raw = text.partition('=')
    if not sep or not key.strip():
        raise ConfigError(f'--set {text!r}: expected KEY=VALUE, e.g. {example}')
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as error:
        raise ConfigError(f'--set {text!r}: value is not valid YAML: {error}') from None
    return key.strip().split('.'), value


def parse_named_overrides(items, example: str = 'fast:guard=false') -> dict[str, dict]:
    """Parse repeated ``NAME:KEY=VALUE`` texts into {NAME: {'KEY': value}} (a NAME may repeat)."""
    named: dict[str, dict] = {}
    for text in items:
        name, sep, setting = text.partition(':')
        if not sep or not name.strip():
            raise ConfigError(f'{text!r}: expected NAME:KEY=VALUE, e.g. {example}')
        keys, value = parse_override(setting, example=example.partition(':')[2])
        named.setdefault(name.strip(), {})['.'.join(keys)] = value
    return named
