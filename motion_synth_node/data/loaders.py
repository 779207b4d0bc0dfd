"""Find motion files and load them as clips, whatever their format."""
from __future__ import annotations

import glob
from collections.abc import Iterable
from pathlib import Path

from motion_synth_node.bag.storage import STORAGE_SUFFIXES, storage_files
from motion_synth_node.data.clip import Clip
from motion_synth_node.data.rosbag import bag_folder
from motion_synth_node.errors import ConfigError, MotionDataError

#: file suffixes :func:`load_clips` reads (and rosbag2 folders)
MOTION_SUFFIXES = ('.txt', '.json', '.bvh', '.csv', '.npz')
#: the source word that stands for every humanoid clip shipped with pybullet
PYBULLET = 'pybullet'


def expand_sources(sources: Iterable[str | Path]) -> list[Path]:
    """Expand ``pybullet``, directories (recursively) and glob patterns into motion files.

    Skeleton JSON files beside CSV/NPZ data are not motion files and are skipped
    in directories. MotionDataError for a path that does not exist or a
    directory without motion files.
    """
    paths: list[Path] = []
    for source in sources:
        text = str(source)
        if text == PYBULLET:
            from motion_synth_node.data.deepmimic import pybullet_clip_paths
            paths.extend(pybullet_clip_paths())
            continue
        path = Path(text).expanduser()
        if bag_folder(path) is not None:
            paths.append(bag_folder(path))
        elif path.is_dir():
            found = _motion_files(path)
            if not found:
                raise MotionDataError(_unclosed_bag(path) or f'{path}: no motion files '
                                      f'({", ".join(MOTION_SUFFIXES)}) in this folder')
            paths.extend(found)
        elif path.is_file() and path.suffix.lower() in STORAGE_SUFFIXES:
            raise MotionDataError(_unclosed_bag(path.parent))
        elif path.exists():
            paths.append(path)
        elif any(ch in text for ch in '*?['):
            found = sorted(Path(p) for p in glob.glob(text, recursive=True) if _is_motion_file(Path(p)))
            if not found:
                raise MotionDataError(f'{text}: the pattern matches no motion files')
            paths.extend(found)
        else:
            raise MotionDataError(f'{path}: no such file or directory')
    unique = list(dict.fromkeys(p.resolve() for p in paths))
    return unique


def _unclosed_bag(folder: Path) -> str | None:
    """Return the error for a folder of rosbag2 storage files without metadata.yaml, else None."""
    storage = [p.name for p in storage_files(folder)]
    if not storage:
        return None
    named = ', '.join(storage[:3]) + (', ...' if len(storage) > 3 else '')
    return (f'{folder}: rosbag2 storage ({named}) without metadata.yaml: the recording did not close '
            '(e.g. it was killed); training reads closed bags only. '
            f'`ros2 bag reindex {folder}` writes the metadata; `motion-synth bag eval` reads what it can '
            'of such a bag')


def _motion_files(folder: Path) -> list[Path]:
    """Motion files and rosbag2 folders under ``folder``, sorted; a bag's own files are not listed."""
    bags = sorted(p.parent for p in folder.rglob('metadata.yaml') if bag_folder(p.parent) is not None)
    files = [p for p in folder.rglob('*') if p.is_file() and _is_motion_file(p)
             and not any(bag in p.parents for bag in bags)]
    return sorted(files + bags)


def _is_motion_file(path: Path) -> bool:
    if path.suffix.lower() not in MOTION_SUFFIXES:
        return False
    if path.suffix.lower() == '.json':  # skeleton descriptions, not DeepMimic motions
        return not (path.name.endswith('.skeleton.json') or path.name == 'skeleton.json')
    return True


def load_clip(path: str | Path, label: str | None = None, bvh_scale: float | None = None,
              rosbag_topic: str | None = None) -> Clip:
    """Load one motion file by its format (DeepMimic .txt/.json, .bvh, .csv/.npz + skeleton JSON, rosbag2)."""
    path = Path(path)
    if bag_folder(path) is not None:
        from motion_synth_node.data.rosbag import load_rosbag
        if isinstance(rosbag_topic, list):
            raise MotionDataError(f'{path}: several rosbag topics {rosbag_topic} are several streams, not '
                                  'one clip; load them with load_takes or load_clips')
        return load_rosbag(path, topic=rosbag_topic, label=label)
    if not path.is_file():
        raise MotionDataError(f'{path}: no such file')
    suffix = path.suffix.lower()
    if suffix in ('.txt', '.json'):
        from motion_synth_node.data.deepmimic import load_deepmimic
        return load_deepmimic(path, label=label)
    if suffix == '.bvh':
        from motion_synth_node.data.bvh import load_bvh
        return load_bvh(path, label=label, scale=bvh_scale)
    if suffix in ('.csv', '.npz'):
        from motion_synth_node.data.positions import load_positions
        return load_positions(path, label=label)
    raise MotionDataError(f'{path}: unknown motion format {suffix!r}; '
                          f'readable: {", ".join(MOTION_SUFFIXES)}')


def load_takes(path: str | Path, label: str | None = None, bvh_scale: float | None = None,
               rosbag_topic: str | list[str] | None = None) -> list[Clip]:
    """Load one motion file or rosbag2 recording as its clips: one, or a bag's takes (gaps, labels).

    ``rosbag_topic``: a bag's skeleton topic (None: its only one), or a list of topics, each read as
    a stream of its own (:func:`~motion_synth_node.data.rosbag.load_rosbag_streams`).
    """
    if bag_folder(path) is not None:
        from motion_synth_node.data.rosbag import load_rosbag_streams, load_rosbag_takes
        if isinstance(rosbag_topic, list):
            return load_rosbag_streams(path, rosbag_topic, label=label)
        return load_rosbag_takes(path, topic=rosbag_topic, label=label)
    return [load_clip(path, label=label, bvh_scale=bvh_scale, rosbag_topic=rosbag_topic)]


def load_clips(paths: Iterable[str | Path], labels: dict[str, str] | None = None,
               bvh_scale: float | None = None, rosbag_topic: str | list[str] | None = None) -> list[Clip]:
    """Load motion files (or ``pybullet`` / directories / globs) as clips.

    Args:
        paths: files, directories, glob patterns or the word ``pybullet``.
        labels: optional take id (file stem) -> label overrides.
        bvh_scale: metres per BVH unit (None: guessed from the skeleton's size).
        rosbag_topic: skeleton topic of rosbag2 recordings (None: their only one), or a list of
            topics, each a stream of takes of its own (``<bag><topic>``).

    Take ids are file stems; where two files share a stem, their parent folder
    names are prefixed (``walk/01`` and ``run/01``). A ``labels`` key is a file
    stem or a take id; ConfigError for keys that name neither.

    """
    labels = labels or {}
    files, clips = [], []
    for path in expand_sources(paths):
        loaded = load_takes(path, label=labels.get(path.stem), bvh_scale=bvh_scale, rosbag_topic=rosbag_topic)
        clips += loaded
        files += [path] * len(loaded)
    stems = [clip.take for clip in clips]
    for clip, path in zip(clips, files, strict=True):
        if stems.count(clip.take) > 1:
            clip.take = f'{path.parent.name}/{clip.take}'
        if clip.take in labels:  # a take id (folder-prefixed, or a skeleton JSON's "take")
            clip.label = labels[clip.take]
    known = {path.stem for path in files} | {clip.take for clip in clips}
    unknown = sorted(set(labels) - known)
    if unknown:
        raise ConfigError(f'labels names takes that are not in the data: {unknown}; '
                          f'takes: {", ".join(sorted({clip.take for clip in clips}))}')
    return clips
