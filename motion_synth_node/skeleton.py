"""Skeleton topology: joint names, parents, bones and left/right pairs (ROS-free).

A skeleton travels with every clip, prepared dataset and checkpoint as JSON,
so a model always knows which joint is which.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Skeleton:
    """Joint topology of a motion; positions elsewhere are (..., J, 3) in this joint order.

    Attributes:
        joint_names: J unique names; index 0 is the root.
        parents: J parent indices, -1 for the root; a parent precedes its children.
        mirror_pairs: (left, right) joint index pairs swapped by mirroring.
        heading_joints: (left, right) joint pair (hips, or shoulders) whose
            horizontal direction defines the body heading, or None.

    """

    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    mirror_pairs: tuple[tuple[int, int], ...] = field(default=())
    heading_joints: tuple[int, int] | None = None

    def __post_init__(self):
        object.__setattr__(self, 'joint_names', tuple(str(n) for n in self.joint_names))
        object.__setattr__(self, 'parents', tuple(int(p) for p in self.parents))
        object.__setattr__(self, 'mirror_pairs', tuple((int(a), int(b)) for a, b in self.mirror_pairs))
        if self.heading_joints is not None:
            object.__setattr__(self, 'heading_joints', tuple(int(i) for i in self.heading_joints))
        self._validate()

    def _validate(self):
        count = len(self.joint_names)
        if count == 0:
            raise ValueError('a skeleton needs at least one joint')
        if len(set(self.joint_names)) != count:
            raise ValueError(f'joint names are not unique: {self.joint_names}')
        if len(self.parents) != count:
            raise ValueError(f'{len(self.parents)} parents for {count} joints')
        if self.parents[0] != -1:
            raise ValueError('joint 0 must be the root (parent -1)')
        for child, parent in enumerate(self.parents[1:], start=1):
            if not 0 <= parent < child:
                raise ValueError(f'joint {self.joint_names[child]!r} has parent {parent}; '
                                 'parents must precede their children')
        for pair in (*self.mirror_pairs, *([self.heading_joints] if self.heading_joints else [])):
            if not all(0 <= i < count for i in pair):
                raise ValueError(f'joint pair {pair} out of range for {count} joints')

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return len(self.joint_names)

    @property
    def bones(self) -> tuple[tuple[int, int], ...]:
        """(parent, child) joint index pairs: the set S of the skeleton loss."""
        return tuple((parent, child) for child, parent in enumerate(self.parents) if parent >= 0)

    def index(self, joint_name: str) -> int:
        """Return the index of ``joint_name``; KeyError names the valid joints."""
        try:
            return self.joint_names.index(joint_name)
        except ValueError:
            raise KeyError(f'unknown joint {joint_name!r}; joints: {", ".join(self.joint_names)}') from None

    def mirror_permutation(self) -> np.ndarray:
        """Return (J,) joint indices that swap every left/right pair."""
        permutation = np.arange(self.num_joints)
        for left, right in self.mirror_pairs:
            permutation[left], permutation[right] = right, left
        return permutation

    def bone_lengths(self, positions: np.ndarray) -> np.ndarray:
        """Return bone lengths (..., B) of positions (..., J, 3), in bone order."""
        parents, children = np.array(self.bones, dtype=np.int64).reshape(-1, 2).T
        return np.linalg.norm(positions[..., children, :] - positions[..., parents, :], axis=-1)

    def to_dict(self) -> dict:
        """Return a JSON-able dict."""
        return {
            'joint_names': list(self.joint_names),
            'parents': list(self.parents),
            'mirror_pairs': [list(pair) for pair in self.mirror_pairs],
            'heading_joints': list(self.heading_joints) if self.heading_joints else None,
        }

    @classmethod
    def from_dict(cls, data: dict) -> Skeleton:
        """Build from :meth:`to_dict` output; ValueError on missing or bad fields."""
        try:
            return cls(joint_names=data['joint_names'], parents=data['parents'],
                       mirror_pairs=data.get('mirror_pairs') or (),
                       heading_joints=data.get('heading_joints'))
        except (KeyError, TypeError) as error:
            raise ValueError(f'bad skeleton description: {error!r}') from None

    def to_json(self) -> str:
        """Return the skeleton as a JSON string."""
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> Skeleton:
        """Parse :meth:`to_json` output."""
        return cls.from_dict(json.loads(text))


# Left/right spellings in joint names, tried in this order: (left, right) regex pairs.
_SIDE_PATTERNS = (
    (r'Left', 'Right'), (r'left', 'right'), (r'LEFT', 'RIGHT'),
    (r'^L(?=[A-Z_\-.])', 'R'), (r'(?<=[:_\-.])L(?=[A-Z_\-.])', 'R'),  # LHip, mixamorig:LHand, j_L_arm
    (r'^l(?=[_\-.])', 'r'), (r'(?<=[_\-.])l(?=[_\-.]|$)', 'r'),       # l_hip, hip_l, hip.l
    (r'(?<=[_\-.])L$', 'R'),                                            # Hip_L, Hip.L
)
_HEADING_WORDS = (('hip', 'upleg', 'thigh', 'femur', 'leg'), ('shoulder', 'clavicle', 'collar', 'arm'))


def _swap_side(name: str, left: str, right: str) -> str | None:
    import re
    swapped = re.sub(left, right, name, count=1)
    return swapped if swapped != name else None


def mirror_pairs_from_names(joint_names) -> tuple[tuple[int, int], ...]:
    """Return (left, right) index pairs found in names (``LeftArm``/``RightArm``, ``l_hip``/``r_hip``)."""
    names = list(joint_names)
    index = {name: i for i, name in enumerate(names)}
    pairs, used = [], set()
    for i, name in enumerate(names):
        for left, right in _SIDE_PATTERNS:
            partner = _swap_side(name, left, right)
            if partner is not None and partner in index and i not in used and index[partner] not in used:
                pairs.append((i, index[partner]))
                used.update((i, index[partner]))
                break
    return tuple(pairs)


def heading_joints_from_names(joint_names, mirror_pairs, rest_positions=None) -> tuple[int, int] | None:
    """Return the (left, right) pair defining the heading: hips (up-legs, thighs) first, else shoulders.

    Words are tried in order (``hip``, ``upleg``, ``thigh``, ``femur``, ``leg``,
    then ``shoulder``, ``clavicle``, ``collar``, ``arm``); among the pairs
    with a word, the one nearest the root wins. With ``rest_positions``
    (J, 3), pairs less than 1 % of the skeleton's size apart are skipped
    (CMU's ``LHipJoint``/``RHipJoint`` both sit on the root).
    """
    names = [name.lower() for name in joint_names]
    parents_first = sorted(mirror_pairs)  # joints nearer the root come first in a skeleton
    separated = None
    if rest_positions is not None:
        rest = np.asarray(rest_positions, dtype=np.float64)
        size = float((rest.max(axis=0) - rest.min(axis=0)).max()) or 1.0
        separated = {pair for pair in parents_first
                     if np.linalg.norm(rest[pair[0]] - rest[pair[1]]) > 0.01 * size}
    for words in _HEADING_WORDS:
        for word in words:
            for pair in parents_first:
                if word in names[pair[0]] and (separated is None or pair in separated):
                    return pair
    return None
