"""Reading YAML config files with errors a user can act on."""
from pathlib import Path

from motion_synth_node.errors import ConfigError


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
