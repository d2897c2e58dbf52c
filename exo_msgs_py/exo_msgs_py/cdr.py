"""CDR serialization of rclpy messages with the exact length.

Why: rclpy's `serialize_message` returns rmw_fastrtps' *estimated* size, which counts 8-byte
alignment for an empty `float64[]`/`int64[]` sequence, so e.g. a JointState without velocity
and effort comes out 8 bytes too long. Those trailing bytes are harmless to rclpy and mcap_ros2,
but rosbags refuses the message ("CDR message size mismatch"), and the contract requires that
recordings open in rosbags. `serialize` trims them, walking the message's rosidl type tree to
find the true end; types that cannot carry the excess are returned untouched, without a walk.
"""

from __future__ import annotations

from functools import lru_cache

from rclpy.serialization import serialize_message
from rosidl_parser.definition import (
    AbstractSequence,
    AbstractString,
    AbstractType,
    AbstractWString,
    Array,
    BasicType,
    NamespacedType,
)

from exo_msgs_py.definitions import message_class

ENCAPSULATION_SIZE = 4
_BASIC_SIZES = {
    "boolean": 1, "octet": 1, "char": 1, "wchar": 2, "int8": 1, "uint8": 1, "int16": 2,
    "uint16": 2, "int32": 4, "uint32": 4, "float": 4, "int64": 8, "uint64": 8, "double": 8,
    "long double": 16,
}


class CdrLengthError(TypeError):
    """A field type the length walk does not handle (wide strings)."""

    def __init__(self, type_name: str, problem: str) -> None:
        super().__init__(type_name, problem)
        self.type_name = type_name
        self.problem = problem

    def __str__(self) -> str:
        return f"{self.type_name}: {self.problem}"


def _align(pos: int, size: int) -> int:
    return pos + (-pos % size)


def _fields(cls: type) -> tuple[tuple[str, AbstractType], ...]:
    return tuple(zip(cls.get_fields_and_field_types().keys(), cls.SLOT_TYPES))


def _class_of(slot: NamespacedType) -> type:
    return message_class(f"{slot.namespaces[0]}/msg/{slot.name}")


def _end(value: object, slot: AbstractType, pos: int) -> int:
    """Position after `value` of type `slot` serialized from `pos` (0 = after encapsulation)."""
    if isinstance(slot, BasicType):
        size = _BASIC_SIZES[slot.typename]
        return _align(pos, min(size, 8)) + size
    if isinstance(slot, AbstractWString):
        raise CdrLengthError(str(slot), "wide strings are not supported")
    if isinstance(slot, AbstractString):
        return _align(pos, 4) + 4 + len(value.encode()) + 1
    if isinstance(slot, NamespacedType):
        for name, field_slot in _fields(_class_of(slot)):
            pos = _end(getattr(value, name), field_slot, pos)
        return pos
    if isinstance(slot, (AbstractSequence, Array)):
        if isinstance(slot, AbstractSequence):
            pos = _align(pos, 4) + 4
        return _elements_end(value, slot.value_type, pos)
    raise CdrLengthError(str(slot), "unknown field type")


def _elements_end(values: object, element: AbstractType, pos: int) -> int:
    count = len(values)
    if count == 0:
        return pos
    if isinstance(element, BasicType):
        size = _BASIC_SIZES[element.typename]
        return _align(pos, min(size, 8)) + count * size
    for value in values:
        pos = _end(value, element, pos)
    return pos


def _may_overestimate(slot: AbstractType, seen: frozenset[str] = frozenset()) -> bool:
    """Whether a type contains a sequence of 8-byte primitives (the estimate's blind spot)."""
    if isinstance(slot, AbstractSequence) and isinstance(slot.value_type, BasicType):
        return _BASIC_SIZES[slot.value_type.typename] >= 8
    if isinstance(slot, (AbstractSequence, Array)):
        return _may_overestimate(slot.value_type, seen)
    if isinstance(slot, NamespacedType):
        key = "/".join((*slot.namespaces, slot.name))
        return key not in seen and any(_may_overestimate(s, seen | {key}) for _, s in _fields(_class_of(slot)))
    return False


@lru_cache(maxsize=None)
def _needs_trim(cls: type) -> bool:
    return any(_may_overestimate(slot) for _, slot in _fields(cls))


def cdr_length(msg: object) -> int:
    """Exact CDR length of `msg`, encapsulation header included."""
    pos = 0
    for name, slot in _fields(type(msg)):
        pos = _end(getattr(msg, name), slot, pos)
    return ENCAPSULATION_SIZE + pos


def serialize(msg: object) -> bytes:
    """`serialize_message(msg)` without the estimate's trailing bytes."""
    data = serialize_message(msg)
    if not _needs_trim(type(msg)):
        return data
    return data[: cdr_length(msg)]
