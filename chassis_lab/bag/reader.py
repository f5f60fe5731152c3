"""Reading a recording: a single ``.mcap`` file, or a rosbag2 bag directory (``metadata.yaml`` and
its files). No ROS needed: messages decode with the definitions stored in the file.

Files are read front to back, so a recording whose writer was killed (no summary, a last record
cut short) reads up to its last complete chunk; :attr:`Recording.recovery` says what was kept.
"""
from dataclasses import dataclass, field
from pathlib import Path

from mcap.writer import MCAP0_MAGIC
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
import yaml

from .qos import load_profiles


class RecordingError(ValueError):
    """A path that is not a readable recording."""


@dataclass
class Topic:
    """One recorded topic."""

    name: str
    type: str                       #: e.g. sensor_msgs/msg/JointState
    offers: list                    #: offered QoS profiles (qos.load_profiles dicts)
    schema: Schema = None
    count: int = 0                  #: messages read


@dataclass
class RawMessage:
    topic: str
    log_ns: int
    publish_ns: int
    data: bytes


@dataclass
class Recording:
    """Everything read from a recording, messages in log-time order."""

    path: Path
    files: list
    topics: dict = field(default_factory=dict)       #: name → Topic
    messages: list = field(default_factory=list)     #: RawMessage, by log time
    metadata: dict = field(default_factory=dict)     #: MCAP metadata records, name → dict
    recovery: list = field(default_factory=list)     #: one line per file that was not closed

    @property
    def complete(self):
        """True when every file was closed properly by its writer."""
        return not self.recovery

    def of(self, topic):
        """The raw messages of one topic."""
        return [m for m in self.messages if m.topic == topic]

    def decoded(self, topic):
        """(log_ns, message) of one topic, decoded with its recorded definition. A message that
        does not decode with it is left out and counted in :attr:`recovery`; a definition that
        does not parse is a RecordingError."""
        from mcap_ros2._dynamic import generate_dynamic
        info = self.topics[topic]
        try:
            decode = generate_dynamic(info.schema.name,
                                      info.schema.data.decode())[info.schema.name]
        except Exception as e:     # noqa: BLE001 (a definition read from the file)
            raise RecordingError(f'{self.path}: the recorded definition of {topic} '
                                 f'({info.type or "no type"}) does not parse ({_what(e)})') from None
        out, bad = [], 0
        for m in self.messages:
            if m.topic == topic:
                try:
                    out.append((m.log_ns, decode(m.data)))
                except Exception:     # noqa: BLE001 (bytes read from the file)
                    bad += 1
        if bad:
            note = f'{topic}: {bad} messages do not decode with its recorded definition; left out'
            if note not in self.recovery:
                self.recovery.append(note)
        return out

    @property
    def start_ns(self):
        return self.messages[0].log_ns if self.messages else 0

    @property
    def duration_ns(self):
        return self.messages[-1].log_ns - self.messages[0].log_ns if self.messages else 0


def _bag_info(path, meta_file):
    """The ``rosbag2_bagfile_information`` of a bag's metadata.yaml; RecordingError naming what is
    wrong with it."""
    try:
        info = yaml.safe_load(meta_file.read_text(errors='replace'))
    except yaml.YAMLError as e:
        where = getattr(e, 'problem_mark', None)
        raise RecordingError(f'{meta_file}: not valid YAML'
                             + (f' (line {where.line + 1})' if where else '')) from None
    info = info.get('rosbag2_bagfile_information') if isinstance(info, dict) else None
    if not isinstance(info, dict):
        raise RecordingError(f'{meta_file}: no rosbag2_bagfile_information mapping')
    files = info.get('relative_file_paths')
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files) or not files:
        raise RecordingError(f'{meta_file}: relative_file_paths is not a list of file names')
    if info.get('storage_identifier', 'mcap') != 'mcap':
        raise RecordingError(f'{path}: storage {info["storage_identifier"]!r} is not mcap')
    topics = info.get('topics_with_message_count') or []
    if not isinstance(topics, list):
        raise RecordingError(f'{meta_file}: topics_with_message_count is not a list')
    return info


def recording_files(path):
    """The MCAP files of a recording path, and the bag metadata when it is a bag directory."""
    path = Path(path)
    if path.is_dir():
        meta_file = path / 'metadata.yaml'
        if meta_file.is_file():
            info = _bag_info(path, meta_file)
            return [path / p for p in info['relative_file_paths']], info
        files = sorted(path.glob('*.mcap'))
        if not files:
            raise RecordingError(f'{path}: no metadata.yaml and no .mcap file')
        return files, None
    if not path.exists():
        raise RecordingError(f'{path}: no such file or directory')
    return [path], None


def open_recording(path):
    """Read a recording (see the module docstring)."""
    files, bag_info = recording_files(path)
    rec = Recording(path=Path(path), files=files)
    bag_offers = {}
    for t in (bag_info or {}).get('topics_with_message_count') or []:
        meta = t.get('topic_metadata') if isinstance(t, dict) else None
        if isinstance(meta, dict) and isinstance(meta.get('name'), str):
            bag_offers[meta['name']] = meta.get('offered_qos_profiles', '')
    present = [f for f in files if f.is_file()]
    if bag_info is not None and len(present) < len(files):
        missing = [f.name for f in files if not f.is_file()]
        if not present:
            raise RecordingError(f'{path}: none of the files metadata.yaml lists exists '
                                 f'({", ".join(missing)})')
        rec.recovery.append(f'{", ".join(missing)}: listed in metadata.yaml but missing')
    for f in present:
        _read_file(rec, f, bag_offers, alone=len(present) == 1)
    rec.messages.sort(key=lambda m: m.log_ns)   # stable: write order within equal stamps
    return rec


def _what(e):
    """What went wrong, in a few words: the file ends inside a record, or the exception's type and
    text ('struct.error: unpack requires ...')."""
    if type(e).__name__ in ('EndOfFile', 'RecordLengthLimitExceeded', 'EOFError'):
        return 'the file ends inside a record'
    text = str(e).strip()
    return f'{type(e).__name__}: {text}' if text else type(e).__name__


def _records(stream, size):
    """The top-level records of an MCAP stream, chunks whole. Records may not claim more bytes
    than the file has (a flipped length byte would otherwise ask for gigabytes)."""
    return StreamReader(stream, emit_chunks=True, validate_crcs=True,
                        record_size_limit=max(size, 1)).records


def _read_file(rec, path, bag_offers, alone=True):
    """Read one MCAP file into ``rec``. Whatever the file holds, this either adds what it could
    read (with a line in ``rec.recovery`` for anything lost) or raises RecordingError naming the
    file: a file that is not MCAP at all, or, when it is the recording's only file, one from which
    nothing was readable."""
    try:
        size = path.stat().st_size
        stream = open(path, 'rb')
    except OSError as e:
        raise RecordingError(f'{path}: cannot be read ({e.strerror or _what(e)})') from None
    with stream:
        head = stream.read(len(MCAP0_MAGIC))
        if head != MCAP0_MAGIC:
            raise RecordingError(f'{path}: not an MCAP file ('
                                 + (f'{size} bytes, shorter than the MCAP magic)' if size < len(MCAP0_MAGIC)
                                    else 'it does not start with the MCAP magic)'))
        stream.seek(0)
        _read_records(rec, path, _records(stream, size), bag_offers, alone)


def _read_records(rec, path, records, bag_offers, alone):
    schemas, channels = {}, {}
    chunks, lost_chunks, orphans, before = 0, [], 0, len(rec.messages)
    ended = None
    while ended is None:
        # Anything the MCAP library raises while parsing means the bytes are not what they
        # should be: the read stops there and keeps what came before.
        try:
            record = next(records)
        except StopIteration:
            ended = 'no footer'
            break
        except Exception as e:     # noqa: BLE001 (third-party parser on untrusted bytes)
            ended = _what(e)
            break
        parts = [record]
        if isinstance(record, Chunk):
            try:
                parts = breakup_chunk(record, validate_crc=True)
            except Exception as e:     # noqa: BLE001 (a chunk whose bytes were damaged)
                lost_chunks.append(_what(e))
                continue
            chunks += 1
        for r in parts:
            orphans += not _take(rec, r, schemas, channels, bag_offers)
        if isinstance(record, Footer):
            ended = 'footer'
    kept = len(rec.messages) - before
    if ended != 'footer' and not kept and not schemas and not chunks:
        if alone:
            raise RecordingError(f'{path}: no readable record after the MCAP magic ({ended})')
    lines = []
    if ended not in ('footer', 'no footer'):
        lines.append(f'not closed by its writer, or damaged ({ended}); recovered {kept} messages '
                     f'in {chunks} complete chunks; what followed is lost')
    elif ended == 'no footer':
        lines.append(f'ends without a footer; recovered {kept} messages in {chunks} complete chunks')
    if lost_chunks:
        lines.append(f'{len(lost_chunks)} damaged chunks skipped with their messages '
                     f'(first: {lost_chunks[0]})')
    if orphans:
        lines.append(f'{orphans} records of unknown channels or schemas skipped')
    rec.recovery += [f'{path.name}: {line}' for line in lines]


def _take(rec, r, schemas, channels, bag_offers):
    """Add one record; False when it refers to a channel this file never declared."""
    if isinstance(r, Schema):
        schemas[r.id] = r
    elif isinstance(r, Channel):
        channels[r.id] = r.topic
        if r.topic not in rec.topics:
            schema = schemas.get(r.schema_id)
            offers = r.metadata.get('offered_qos_profiles', bag_offers.get(r.topic, ''))
            try:
                profiles = load_profiles(offers)
            except (yaml.YAMLError, TypeError, ValueError, KeyError, AttributeError):
                profiles = []
                rec.recovery.append(f'{r.topic}: unreadable offered_qos_profiles; replayed '
                                    'with the default QoS')
            rec.topics[r.topic] = Topic(r.topic, schema.name if schema else '', profiles, schema)
    elif isinstance(r, Message):
        topic = channels.get(r.channel_id)
        if topic is None:
            return False
        rec.topics[topic].count += 1
        rec.messages.append(RawMessage(topic, r.log_time, r.publish_time, r.data))
    elif isinstance(r, Metadata):
        rec.metadata[r.name] = r.metadata     # a later record of the same name supersedes
    return True
