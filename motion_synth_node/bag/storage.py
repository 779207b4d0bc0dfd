"""rosbag2 files (mcap and sqlite3) read and written with the ``rosbags`` library, damage tolerated.

:func:`open_bag` reads what a bag holds even when it is messy: a folder
without ``metadata.yaml`` or with a broken one (a recording killed with
``kill -9`` never writes it) is read from its storage files; an mcap file
without summary and footer (the same kill) is read up to its last complete
record; a damaged or truncated sqlite3 database up to its first unreadable row. Each such
repair is a line in :attr:`Bag.problems`, and messages come back raw (CDR
bytes) with their log time, so tools deserialise only what they use.

:func:`create_writer` writes rosbag2 bags that ``ros2 bag play`` takes:
metadata.yaml (version 9), offered QoS profiles per topic, and for mcap the
message definitions.
"""
from __future__ import annotations

import heapq
import shutil
import struct
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from motion_synth_node.errors import MotionSynthError

STORAGES = ('mcap', 'sqlite3')
MCAP_MAGIC = b'\x89MCAP0\r\n'
STORAGE_SUFFIXES = ('.mcap', '.db3')


class BagError(MotionSynthError):
    """A bag that cannot be read at all (nothing to salvage)."""


def typestore():
    """Return the rosbags typestore of ROS 2 Kilted (standard message types)."""
    from rosbags.typesys import Stores, get_typestore

    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_KILTED)
    return _TYPESTORE


_TYPESTORE = None


def bag_message_types():
    """Return the skeleton_messages.MessageTypes of rosbags' dataclasses (for writing bags)."""
    import numpy as np

    from motion_synth_node.skeleton_messages import MessageTypes

    types = typestore().types
    return MessageTypes.from_lookup(types.__getitem__,
                                    float_array=lambda values: np.asarray(values, np.float64))


@dataclass
class Topic:
    """One topic of a bag: name, ROS 2 type, message count, QoS profiles offered when recorded."""

    name: str
    msgtype: str
    count: int
    qos: list = field(default_factory=list)       # rosbags.interfaces.Qos
    connections: list = field(default_factory=list)


@dataclass
class Bag:
    """What :func:`open_bag` found: topics, repairs made, and a raw message iterator."""

    path: Path
    storage: str
    topics: dict[str, Topic]
    problems: list[str]
    _readers: list = field(default_factory=list, repr=False)
    _tmp: tempfile.TemporaryDirectory | None = field(default=None, repr=False)

    def messages(self, topics=None) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield (topic, msgtype, log time ns, raw CDR bytes) in log-time order, of ``topics`` (default all).

        A storage that fails midway (a damaged file) ends its part of the
        stream with a line in :attr:`problems`; what was read is kept.
        """
        wanted = None if topics is None else set(topics)
        streams = []
        for index, reader in enumerate(self._readers):
            connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if connections:
                streams.append(self._guarded(reader, connections, index))
        for _, _, topic, msgtype, stamp, raw in heapq.merge(*streams):
            yield topic, msgtype, stamp, raw

    def _guarded(self, reader, connections, index):
        count = 0
        try:
            for connection, stamp, raw in reader.messages(connections=connections):
                count += 1
                yield stamp, index, connection.topic, connection.msgtype, stamp, bytes(raw)
        except Exception as error:  # noqa: BLE001 - sqlite3/mcap raise many kinds on damaged data
            self.problems.append(f'{_name(reader)}: reading stopped after {count} messages: '
                                 f'{type(error).__name__}: {error}; the rest of this file is lost')

    def deserialize(self, raw: bytes, msgtype: str):
        """Return the rosbags message of ``raw`` (CDR) of type ``msgtype`` (a standard ROS 2 type)."""
        return typestore().deserialize_cdr(raw, msgtype)

    def close(self):
        """Close the storage files (and drop recovered copies)."""
        for reader in self._readers:
            try:
                reader.close()
            except Exception:  # noqa: BLE001, S110 - closing a damaged file
                pass
        self._readers = []
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _name(reader) -> str:
    return Path(str(getattr(reader, 'path', '?'))).name


def is_bag(path) -> bool:
    """Whether ``path`` is a rosbag2 recording: a folder with metadata.yaml or storage files, or one."""
    path = Path(path)
    if path.is_file():
        return path.suffix.lower() in STORAGE_SUFFIXES or path.name == 'metadata.yaml'
    return path.is_dir() and ((path / 'metadata.yaml').is_file() or bool(storage_files(path)))


def storage_files(folder: Path) -> list[Path]:
    """Return the rosbag2 storage files (.mcap, .db3) directly in ``folder``, sorted."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in STORAGE_SUFFIXES)


def open_bag(path) -> Bag:
    """Open a rosbag2 bag folder, or one .mcap/.db3 file, for reading; BagError if nothing is readable."""
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if path.name == 'metadata.yaml':
        path = path.parent
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    problems: list[str] = []
    readers = []
    tmp = None
    if path.is_dir() and (path / 'metadata.yaml').is_file():
        try:
            reader = Reader(path)
            reader.open()
            readers = [reader]
        except Exception as error:  # noqa: BLE001 - rosbags raises many kinds on broken metadata
            problems.append(f'{path.name}: cannot be opened through its metadata.yaml '
                            f'({type(error).__name__}: {error}); reading the storage files directly')
    elif path.is_dir():
        if storage_files(path):
            problems.append(f'{path.name}: no metadata.yaml (the recording did not close, e.g. killed); '
                            'reading the storage files directly')
    if not readers:
        files = storage_files(path) if path.is_dir() else [path]
        if not files:
            raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml, .mcap or .db3 file)')
        for file in files:
            reader, note, tmp = _open_storage(file, tmp)
            if note:
                problems.append(note)
            if reader is not None:
                readers.append(reader)
        if not readers:
            raise BagError(f'{path}: nothing readable: ' + '; '.join(problems))
    files = storage_files(path) if path.is_dir() else [path]
    storage = 'sqlite3' if any(f.suffix.lower() == '.db3' for f in files) else 'mcap'
    topics: dict[str, Topic] = {}
    for reader in readers:
        for connection in reader.connections:
            topic = topics.setdefault(connection.topic, Topic(connection.topic, connection.msgtype, 0))
            if topic.msgtype != connection.msgtype:
                problems.append(f'topic {connection.topic} recorded with two types ({topic.msgtype}, '
                                f'{connection.msgtype}); the second is ignored')
                continue
            topic.count += connection.msgcount
            topic.qos = topic.qos or list(getattr(connection.ext, 'offered_qos_profiles', []) or [])
            topic.connections.append(connection)
    return Bag(path=path, storage=storage, topics=topics, problems=problems, _readers=readers, _tmp=tmp)


def _open_storage(file: Path, tmp):
    """Return (opened rosbags Reader or None, a problem line or '', the temp dir for recovered copies)."""
    from rosbags.rosbag2 import Reader

    try:
        reader = Reader(file)
        reader.open()
        return reader, '', tmp
    except Exception as error:  # noqa: BLE001
        first = f'{type(error).__name__}: {error}'
    tmp = tmp or tempfile.TemporaryDirectory(prefix='motion_synth_bag_')
    copy = Path(tmp.name) / file.name
    mcap = file.suffix.lower() == '.mcap'
    try:
        records = recover_mcap(file, copy) if mcap else recover_sqlite(file, copy)
        reader = Reader(copy)
        reader.open()
    except Exception as error:  # noqa: BLE001
        return None, (f'{file.name}: unreadable ({first}) and not recoverable '
                      f'({type(error).__name__}: {error})'), tmp
    if mcap:
        return reader, (f'{file.name}: no summary/footer (the recording did not close, e.g. killed): '
                        f'read its {records} complete mcap records (chunks of messages); anything after '
                        'them is lost'), tmp
    return reader, (f'{file.name}: damaged or truncated database ({first}): recovered its first {records} '
                    'messages; the rest is lost'), tmp


def recover_mcap(source: Path, target: Path) -> int:
    """Copy the whole records of a truncated mcap ``source`` to ``target``, close it; return their count.

    MCAP records are opcode (1 byte), length (uint64 LE), content. The copy
    ends after the last record that is whole, then gets a DataEnd record, a
    footer with no summary and the closing magic: what a reader needs to scan
    it (rosbags then indexes it by scanning).
    """
    data = source.read_bytes()
    if not data.startswith(MCAP_MAGIC):
        raise BagError(f'{source.name}: not an mcap file (bad magic)')
    position, records = len(MCAP_MAGIC), 0
    while position + 9 <= len(data):
        opcode = data[position]
        (length,) = struct.unpack_from('<Q', data, position + 1)
        end = position + 9 + length
        if end > len(data) or opcode in (0x0F, 0x02):      # cut mid-record, or the data section ended
            break
        position, records = end, records + 1
    if records == 0:
        raise BagError(f'{source.name}: no complete record')
    with target.open('wb') as handle:
        handle.write(data[:position])
        handle.write(b'\x0f' + struct.pack('<QI', 4, 0))                    # DataEnd, no CRC
        handle.write(b'\x02' + struct.pack('<QQQI', 20, 0, 0, 0))          # Footer: no summary
        handle.write(MCAP_MAGIC)
    return records


def recover_sqlite(source: Path, target: Path) -> int:
    """Copy the readable part of a damaged rosbag2 sqlite3 ``source`` to ``target``; return its messages.

    A file cut short (a recording killed mid-write, a partial copy) declares
    more pages in its header than it has; with the header's page count set to
    the whole pages present, SQLite reads the tables up to the first missing
    page. The schema, topics and message definitions are copied, then messages
    in insertion order until the first unreadable one, into a clean database
    (a fresh index) that rosbags reads normally. A deep cut that took the
    table's interior pages (written late, near the end) leaves nothing
    reachable: BagError.
    """
    import sqlite3

    data = bytearray(source.read_bytes())
    if not data.startswith(b'SQLite format 3\x00'):
        raise BagError(f'{source.name}: not an sqlite3 file')
    (page_size,) = struct.unpack_from('>H', data, 16)
    page_size = 65536 if page_size == 1 else page_size
    pages = len(data) // page_size
    if pages < 2:
        raise BagError(f'{source.name}: not one whole page of data')
    patched = target.with_suffix('.damaged')
    del data[pages * page_size:]
    struct.pack_into('>I', data, 28, pages)
    patched.write_bytes(bytes(data))
    damaged = sqlite3.connect(f'file:{patched}?mode=ro', uri=True)
    clean = sqlite3.connect(target)
    count = 0
    try:
        tables = damaged.execute('SELECT name, sql FROM sqlite_master WHERE sql IS NOT NULL').fetchall()
        for _, sql in tables:
            clean.execute(sql)
        for name, _ in tables:
            if name in ('messages', 'timestamp_idx') or name.startswith('sqlite_'):
                continue
            try:
                rows = damaged.execute(f'SELECT * FROM "{name}"').fetchall()
            except sqlite3.DatabaseError:
                continue
            if rows:
                marks = ','.join('?' * len(rows[0]))
                clean.executemany(f'INSERT INTO "{name}" VALUES ({marks})', rows)
        try:
            for row in damaged.execute('SELECT * FROM messages ORDER BY rowid'):
                marks = ','.join('?' * len(row))
                clean.execute(f'INSERT INTO messages VALUES ({marks})', row)
                count += 1
        except sqlite3.DatabaseError:
            pass                                  # the first missing page: the rest is lost
        clean.commit()
    finally:
        damaged.close()
        clean.close()
        patched.unlink()
    if not count:
        raise BagError(f'{source.name}: no readable message')
    return count


def qos_profile(reliable: bool = True, depth: int | None = 10, transient_local: bool = False):
    """Return a rosbags Qos as written into the bag's metadata (history keep-last ``depth``).

    ``depth`` None: history unknown, depth 0 (a discovered publisher: DDS does not announce history).
    """
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    infinite = QosTime(sec=0, nsec=0)
    history = QosHistory.UNKNOWN if depth is None else QosHistory.KEEP_LAST
    return Qos(history=history, depth=0 if depth is None else depth,
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               deadline=infinite, lifespan=infinite, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=infinite, avoid_ros_namespace_conventions=False)


def create_writer(path, storage: str = 'mcap', overwrite: bool = False):
    """Return an unopened rosbags Writer for a new bag folder ``path`` (``storage`` mcap or sqlite3)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    if storage not in STORAGES:
        raise BagError(f'storage {storage!r} is not one of {", ".join(STORAGES)}')
    path = Path(path)
    if path.exists():
        if not overwrite:
            raise BagError(f'{path} exists already; choose a new name (or --overwrite)')
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    return Writer(path, version=9, storage_plugin=plugin)


def flush_writer(writer) -> None:
    """Put on disk what an open rosbags writer holds, so a recording killed later keeps it.

    rosbags (0.11) keeps an mcap chunk in memory until it holds 1 MiB and commits sqlite3 only on
    close: a recording killed with SIGKILL kept nothing (an empty .mcap, an empty database).
    Here the pending mcap chunk, if it holds messages, is closed and the file flushed, or the
    sqlite3 transaction committed; :func:`open_bag` reads such a bag without its metadata.yaml.
    """
    backend = getattr(writer, 'storage', None)
    if backend is None:
        return
    if hasattr(backend, 'conn'):                                  # sqlite3
        backend.conn.commit()
    elif hasattr(backend, 'close_chunk') and hasattr(backend, 'bio'):   # mcap
        if getattr(backend.chunk, 'msgs', None):
            backend.close_chunk()
        backend.bio.flush()


def add_topic(writer, topic: str, msgtype: str, qos=None, msgdef: str | None = None,
              rihs01: str | None = None):
    """Add a connection for ``topic`` to an open writer (message definition from the typestore if known).

    ``qos``: one rosbags Qos (default :func:`qos_profile`) or a list, one per publisher (may be empty).
    """
    profiles = list(qos) if isinstance(qos, list) else [qos or qos_profile()]   # a Qos is a tuple
    if msgdef is not None:
        return writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs01,
                                     offered_qos_profiles=profiles)
    return writer.add_connection(topic, msgtype, typestore=typestore(), offered_qos_profiles=profiles)
