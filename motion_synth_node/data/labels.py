"""Action labels and take ids from file names."""
from __future__ import annotations

import re
from pathlib import Path

#: file-name stems that name the same action differently
LABEL_ALIASES = {'walk_forward': 'walk'}

#: prefixes that name the character or data set, not the action
_PREFIXES = ('humanoid3d_',)


def label_from_path(path: str | Path) -> str:
    """Return the action label a file name implies.

    ``humanoid3d_walk.txt`` -> ``walk``, ``walker/0walk_forward.txt`` -> ``walk``,
    ``turn_left1.txt`` -> ``turn_left``, ``Run-03.bvh`` -> ``run``: lower case,
    dataset prefixes and leading/trailing take numbers stripped, aliases merged.
    A stem that is only numbers (``02_01.bvh``) is returned whole.
    """
    stem = Path(path).stem.lower()
    for prefix in _PREFIXES:
        if stem.startswith(prefix):
            stem = stem[len(prefix):]
    label = re.sub(r'^[\d_\-\s.]+|[\d_\-\s.]+$', '', stem)
    label = re.sub(r'[\s\-]+', '_', label)
    return LABEL_ALIASES.get(label, label) or Path(path).stem


def take_from_path(path: str | Path) -> str:
    """Return the take id of a file: its stem."""
    return Path(path).stem
