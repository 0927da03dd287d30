"""Complete ROS 2 message definitions in rosbag2's `ros2msg` encoding, from the .msg files.

The format (rosbag2 docs/message_definition_encoding.md, as rosbag2_cpp's
LocalMessageDefinitionSource writes it): the top-level .msg text first, then every dependency,
depth first in sorted order of the names as written in the referencing file, each once, preceded
by a line of 80 '=' and a line 'MSG: <name>'. The .msg text is the file as installed in
`<share>/<package>/msg/<Type>.msg`, comments included.

The type hash (REP 2011, "RIHS01_" and the hex SHA-256 of the type description) is read from
`<share>/<package>/msg/<Type>.json`, which rosidl_generator_type_description installs beside
the .msg; it is the hash rclpy reports for an endpoint (`TopicEndpointInfo.topic_type_hash`)
and the one rosbag2 writes as channel metadata `topic_type_hash`.
"""

from collections.abc import Callable
from dataclasses import dataclass
import json
from pathlib import Path
import re

SEPARATOR = '=' * 80
SCHEMA_ENCODING = 'ros2msg'

# A field type at the start of a line ("geometry_msgs/Pose" in "geometry_msgs/Pose[] poses").
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_NAME_RE = re.compile(r'^[a-zA-Z][a-zA-Z0-9_]*$')
TYPE_HASH_RE = re.compile(r'^RIHS01_[0-9a-f]{64}$')
PRIMITIVE_TYPES = frozenset(
    {
        'bool',
        'byte',
        'char',
        'float32',
        'float64',
        'int8',
        'uint8',
        'int16',
        'uint16',
        'int32',
        'uint32',
        'int64',
        'uint64',
        'string',
        'wstring',
    }
)


class SchemaError(ValueError):
    """A message type name or definition cannot be resolved to a complete definition."""


@dataclass(frozen=True)
class TypeName:
    """A message type name split into package, interface namespace and type."""

    package: str
    namespace: str  # 'msg' for messages
    name: str

    @classmethod
    def parse(cls, type_name: str) -> 'TypeName':
        """Parse 'pkg/Type' or 'pkg/msg/Type'; raise SchemaError on anything else."""
        parts = type_name.split('/')
        if len(parts) == 2:
            parts = [parts[0], 'msg', parts[1]]
        if len(parts) != 3 or not all(_NAME_RE.match(p) for p in parts):
            raise SchemaError(
                f'message type name {type_name!r} not understood: expected '
                "'package/Type' or 'package/msg/Type'"
            )
        return cls(*parts)

    @property
    def full(self) -> str:
        """The ROS 2 name with namespace, e.g. 'std_msgs/msg/Header'."""
        return f'{self.package}/{self.namespace}/{self.name}'


def parse_msg_dependencies(text: str, package: str) -> set[str]:
    """Names of the non-primitive field types of a .msg text, qualified with `package` if bare."""
    dependencies = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return dependencies


def _ament_share_directory(package: str) -> str:
    from ament_index_python.packages import get_package_share_directory

    return get_package_share_directory(package)


class MessageDefinitionSource:
    """Builds (and caches) complete `ros2msg` definitions from the installed .msg files."""

    def __init__(self, share_directory: Callable[[str], str] | None = None, max_depth: int = 50):
        """`share_directory(package)` gives a package's share dir (default: the ament index)."""
        self._share_directory = share_directory or _ament_share_directory
        self._max_depth = max_depth
        self._texts: dict[str, str] = {}
        self._full: dict[str, str] = {}
        self._hashes: dict[str, str] = {}

    def _path(self, parsed: 'TypeName', suffix: str) -> Path:
        try:
            share = self._share_directory(parsed.package)
        except Exception as exc:  # ament raises PackageNotFoundError (a KeyError)
            raise SchemaError(
                f'package {parsed.package!r} of {parsed.full!r} not found in the ament '
                'index: is the workspace sourced (scripts/env.sh)?'
            ) from exc
        return Path(share) / parsed.namespace / f'{parsed.name}{suffix}'

    def type_hash(self, type_name: str) -> str:
        """The RIHS01 type hash of one type, from its installed type description (.json)."""
        parsed = TypeName.parse(type_name)
        if parsed.full not in self._hashes:
            path = self._path(parsed, '.json')
            try:
                hashes = json.loads(path.read_text())['type_hashes']
                found = next(h['hash_string'] for h in hashes if h['type_name'] == parsed.full)
            except OSError as exc:
                raise SchemaError(f'no type description for {type_name!r} at {path}') from exc
            except (ValueError, KeyError, TypeError, StopIteration) as exc:
                raise SchemaError(
                    f'{path} has no type hash of {parsed.full} (a type description JSON '
                    'with "type_hashes" was expected)'
                ) from exc
            if not isinstance(found, str) or not TYPE_HASH_RE.match(found):
                raise SchemaError(f'{path}: type hash {found!r} is not RIHS01_<64 hex digits>')
            self._hashes[parsed.full] = found
        return self._hashes[parsed.full]

    def msg_text(self, type_name: str) -> str:
        """The .msg file text of one type, as installed."""
        parsed = TypeName.parse(type_name)
        if parsed.full not in self._texts:
            path = self._path(parsed, '.msg')
            try:
                self._texts[parsed.full] = path.read_text()
            except OSError as exc:
                raise SchemaError(f'no .msg definition for {type_name!r} at {path}') from exc
        return self._texts[parsed.full]

    def full_text(self, type_name: str) -> str:
        """The complete definition of `type_name` with every dependency (rosbag2 format)."""
        key = TypeName.parse(type_name).full
        if key not in self._full:
            seen: set[str] = set()
            self._full[key] = self._append(type_name, seen, self._max_depth, type_name)
        return self._full[key]

    def _append(self, type_name: str, seen: set[str], depth: int, root: str) -> str:
        if depth <= 0:
            raise SchemaError(f'dependency recursion too deep resolving {root!r}')
        text = self.msg_text(type_name)
        package = TypeName.parse(type_name).package
        for dependency in sorted(parse_msg_dependencies(text, package)):
            if dependency in seen:
                continue
            seen.add(dependency)
            text += f'\n{SEPARATOR}\nMSG: {dependency}\n'
            text += self._append(dependency, seen, depth - 1, root)
        return text


def split_definition(full_text: str) -> dict[str, str]:
    """Inverse of `full_text` for tests and readers: {'' (root) or dependency name: text}."""
    parts = full_text.split(f'\n{SEPARATOR}\n')
    out = {'': parts[0]}
    for part in parts[1:]:
        header, _, body = part.partition('\n')
        if not header.startswith('MSG: '):
            raise SchemaError(f'malformed definition block header {header!r}')
        out[header[len('MSG: ') :]] = body
    return out
