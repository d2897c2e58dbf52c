"""ros2msg schema text and message classes for a type name.

`msg_definition` reproduces what `ros2 bag record` (rosbag2's LocalMessageDefinitionSource)
stores as an MCAP schema: the root type's `.msg` text, then every dependency, depth first, each
once, after a line of 80 `=` and `MSG: pkg/Type`. Dependencies of one message are visited in
sorted order, as rosbag2 keeps them in a `std::set`.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80
PRIMITIVE_TYPES = frozenset(
    {
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
        "int32", "uint32", "int64", "uint64", "string", "wstring",
    }
)
# The field type of a line: first token, without array suffix `[..]` or string bound `<=N`.
_FIELD_TYPE = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_/]*)")


class UnknownMessageType(LookupError):
    """No installed package provides the message type."""

    def __init__(self, type_name: str, problem: str) -> None:
        super().__init__(type_name, problem)
        self.type_name = type_name
        self.problem = problem

    def __str__(self) -> str:
        return f"message type {self.type_name!r}: {self.problem}"


@dataclass(frozen=True)
class TypeName:
    package: str
    name: str

    @classmethod
    def parse(cls, type_name: str) -> TypeName:
        """Accepts `pkg/msg/Type` and `pkg/Type`."""
        parts = type_name.split("/")
        if len(parts) == 3 and parts[1] == "msg":
            return cls(parts[0], parts[2])
        if len(parts) == 2:
            return cls(parts[0], parts[1])
        raise UnknownMessageType(type_name, "expected 'pkg/msg/Type'")

    @property
    def full(self) -> str:
        return f"{self.package}/msg/{self.name}"

    @property
    def short(self) -> str:
        return f"{self.package}/{self.name}"


def _share_roots() -> list[Path]:
    # AMENT_PREFIX_PATH on a ROS install; the venv's prefix where the PyPI wheels put share/.
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    return [Path(p) / "share" for p in dict.fromkeys(prefixes)]


@lru_cache(maxsize=None)
def msg_file(type_name: str) -> Path:
    parsed = TypeName.parse(type_name)
    for root in _share_roots():
        candidate = root / parsed.package / "msg" / f"{parsed.name}.msg"
        if candidate.is_file():
            return candidate
    raise UnknownMessageType(type_name, f"no {parsed.name}.msg under {_share_roots()}")


def _dependencies(text: str, package: str) -> list[str]:
    """Sorted `pkg/Type` names of the non-primitive fields of one .msg text."""
    found: set[str] = set()
    for line in text.splitlines():
        match = _FIELD_TYPE.match(line.split("#", 1)[0])
        if match is None:
            continue
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


def _append_closure(type_name: TypeName, seen: set[str], parts: list[str]) -> None:
    text = msg_file(type_name.full).read_text()
    parts.append(text)
    for dependency in _dependencies(text, type_name.package):
        if dependency in seen:
            continue
        seen.add(dependency)
        parts.append(f"\n{SEPARATOR}\nMSG: {dependency}\n")
        _append_closure(TypeName.parse(dependency), seen, parts)


@lru_cache(maxsize=None)
def msg_definition(type_name: str) -> str:
    """The ros2msg schema text of `type_name` (`pkg/msg/Type`), with its dependency closure."""
    parts: list[str] = []
    _append_closure(TypeName.parse(type_name), set(), parts)
    return "".join(parts)


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str | None:
    """The type's RIHS01 hash, from the `.json` type description rosidl installs beside the
    .msg (rosbag2 Jazzy stores it as channel metadata `topic_type_hash`); None without one."""
    description = msg_file(type_name).with_suffix(".json")
    if not description.is_file():
        return None
    full = TypeName.parse(type_name).full
    for entry in json.loads(description.read_text()).get("type_hashes", []):
        if entry.get("type_name") == full:
            return entry.get("hash_string")
    return None


@lru_cache(maxsize=None)
def message_class(type_name: str) -> type:
    """The rclpy message class of `type_name`, e.g. `sensor_msgs/msg/Image`."""
    parsed = TypeName.parse(type_name)
    try:
        module = importlib.import_module(f"{parsed.package}.msg")
        return getattr(module, parsed.name)
    except (ImportError, AttributeError) as err:
        raise UnknownMessageType(type_name, f"no Python class ({err})") from err
