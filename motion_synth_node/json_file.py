"""Reading JSON files with errors that name the file and the problem."""
import json
from pathlib import Path

from motion_synth_node.errors import MotionDataError


def read_json(path, what: str = 'JSON', error: type[Exception] = MotionDataError, hint: str = ''):
    """Return the parsed JSON in ``path``; ``error`` (naming the file and ``what`` it should hold) if not.

    ``hint`` is appended to a read failure, e.g. which command writes the file.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as problem:
        raise error(f'{path}: cannot read {what}: {problem}{hint}') from None
    except json.JSONDecodeError as problem:
        raise error(f'{path}: not valid {what} (truncated?): {problem}') from None
