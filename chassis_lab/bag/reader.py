"""Reading a recording: a single ``.mcap`` file, or a rosbag2 bag directory (``metadata.yaml`` and
its files). No ROS needed: messages decode with the definitions stored in the file.

Files are read front to back, so a recording whose writer was killed (no summary, a last record
cut short) reads up to its last complete chunk; :attr:`Recording.recovery` says what was kept.
"""
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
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
        """(log_ns, message) of one topic, decoded with its recorded definition."""
        from mcap_ros2._dynamic import generate_dynamic
        info = self.topics[topic]
        decode = generate_dynamic(info.schema.name, info.schema.data.decode())[info.schema.name]
        return [(m.log_ns, decode(m.data)) for m in self.messages if m.topic == topic]

    @property
    def start_ns(self):
        return self.messages[0].log_ns if self.messages else 0

    @property
    def duration_ns(self):
        return self.messages[-1].log_ns - self.messages[0].log_ns if self.messages else 0


def recording_files(path):
    """The MCAP files of a recording path, and the bag metadata when it is a bag directory."""
    path = Path(path)
    if path.is_dir():
        meta_file = path / 'metadata.yaml'
        if meta_file.exists():
            info = yaml.safe_load(meta_file.read_text())['rosbag2_bagfile_information']
            if info.get('storage_identifier', 'mcap') != 'mcap':
                raise RecordingError(f'{path}: storage {info["storage_identifier"]!r} is not mcap')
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
    bag_offers = {t['topic_metadata']['name']: t['topic_metadata'].get('offered_qos_profiles', '')
                  for t in (bag_info or {}).get('topics_with_message_count', [])}
    for f in files:
        _read_file(rec, f, bag_offers)
    rec.messages.sort(key=lambda m: m.log_ns)   # stable: write order within equal stamps
    return rec


def _read_file(rec, path, bag_offers):
    schemas, channels = {}, {}
    chunks, before = 0, len(rec.messages)
    try:
        with open(path, 'rb') as stream:
            for record in StreamReader(stream, emit_chunks=True).records:
                for r in (breakup_chunk(record) if isinstance(record, Chunk) else [record]):
                    _take(rec, r, schemas, channels, bag_offers)
                chunks += isinstance(record, Chunk)
                if isinstance(record, Footer):
                    return
    except (McapError, EOFError, ValueError, OSError) as e:
        if not schemas and not chunks:
            raise RecordingError(f'{path}: not a readable MCAP file ({e})') from None
        rec.recovery.append(f'{path.name}: not closed by its writer ({type(e).__name__}); '
                            f'recovered {len(rec.messages) - before} messages in {chunks} complete '
                            f'chunks; what followed the last complete chunk is lost')
        return
    rec.recovery.append(f'{path.name}: ends without a footer; recovered {chunks} complete chunks')


def _take(rec, r, schemas, channels, bag_offers):
    if isinstance(r, Schema):
        schemas[r.id] = r
    elif isinstance(r, Channel):
        channels[r.id] = r.topic
        if r.topic not in rec.topics:
            schema = schemas.get(r.schema_id)
            offers = r.metadata.get('offered_qos_profiles', bag_offers.get(r.topic, ''))
            rec.topics[r.topic] = Topic(r.topic, schema.name if schema else '', load_profiles(offers),
                                        schema)
    elif isinstance(r, Message):
        topic = channels[r.channel_id]
        rec.topics[topic].count += 1
        rec.messages.append(RawMessage(topic, r.log_time, r.publish_time, r.data))
    elif isinstance(r, Metadata):
        rec.metadata[r.name] = r.metadata     # a later record of the same name supersedes
