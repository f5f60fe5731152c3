"""Complete message definitions (``ros2msg`` encoding) from the installed message packages.

The format is rosbag2's (its ``docs/message_definition_encoding.md``): the type's own ``.msg``
text, then every type it depends on, recursively and each once, after a line of 80 ``=`` and a
line ``MSG: pkg/Type``. The ``.msg`` files are read from ``share/<pkg>/msg/`` of this Python
environment or of any prefix on ``AMENT_PREFIX_PATH``, exactly as the packages installed them.
"""
import os
from pathlib import Path
import sys

from rosidl_adapter.parser import parse_message_string

SEPARATOR = '=' * 80


class DefinitionNotFound(LookupError):
    """A message type whose .msg file is not installed here."""


def split_type(type_name):
    """('pkg', 'Type') of 'pkg/msg/Type' or 'pkg/Type'."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f'not a message type name: {type_name!r}')


def _share_dirs():
    prefixes = [sys.prefix] + [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                               if p]
    return [Path(p) / 'share' for p in dict.fromkeys(prefixes)]


def msg_file(type_name):
    """Path of the installed .msg file of ``type_name``."""
    pkg, name = split_type(type_name)
    for share in _share_dirs():
        path = share / pkg / 'msg' / f'{name}.msg'
        if path.is_file():
            return path
    raise DefinitionNotFound(f'{pkg}/msg/{name}.msg is not installed in '
                             f'{", ".join(str(s) for s in _share_dirs())}')


def _field_types(pkg, name, text):
    """Base type of each field in order: 'pkg/Type' for messages, the primitive name otherwise."""
    spec = parse_message_string(pkg, name, text)
    return [f.type.type if f.type.is_primitive_type() else f'{f.type.pkg_name or pkg}/{f.type.type}'
            for f in spec.fields]


def _dependencies(pkg, name, text):
    """Field types of one definition that are messages, as 'pkg/Type', in field order."""
    return [t for t in _field_types(pkg, name, text) if '/' in t]


def message_definition(type_name):
    """The complete ``ros2msg`` definition of ``type_name`` (e.g. 'sensor_msgs/msg/JointState')."""
    pkg, name = split_type(type_name)
    text = msg_file(type_name).read_text()
    parts = [text]
    seen = {f'{pkg}/{name}'}
    pending = _dependencies(pkg, name, text)
    while pending:   # depth-first, in field order
        dep = pending.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        dep_pkg, dep_name = split_type(dep)
        dep_text = msg_file(dep).read_text()
        parts.append(f'{SEPARATOR}\nMSG: {dep}\n{dep_text}')
        pending = _dependencies(dep_pkg, dep_name, dep_text) + pending
    return '\n'.join(p if p.endswith('\n') else p + '\n' for p in parts).rstrip('\n') + '\n'
