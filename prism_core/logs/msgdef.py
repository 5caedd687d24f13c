"""A channel's own ROS 2 message definition, read as the generic decoder (``mcap_ros2``) reads it.

The schema record of a ROS 2 channel holds the definition its messages were serialized with, and
that definition, not the schema's name, decides where each field sits in the bytes: another
driver may declare the fields of ``sensor_msgs/msg/JointState`` in another order, a recorder may
write something that is no definition at all. So the definition is flattened to its *wire
signature* (every primitive field in serialization order, with its dotted name and type) and:

- the fast readers (``cdr_fast``), which know the standard layouts, are used for a channel only
  if its signature is the standard one (same fields, types and order: proven to read alike,
  whatever the definition's comments, constants or spelling of type names), or for a JointState
  the standard fields in another order after the header (read in that order);
- any other definition is decoded by the generic decoder built from the file's definition;
- a schema record that cannot be parsed as a definition, or a definition without the fields PRISM
  reads, is refused (``LogFormatError``) before any message is read.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable
from functools import lru_cache

from mcap_ros2._dynamic import TimeDefinition, _for_each_msgdef
from mcap_ros2._vendor.rosidl_adapter.parser import MessageSpecification, Type

from prism_core.logs import schema as S
from prism_core.logs.cdr_fast import JOINT_FIELDS
from prism_core.logs.errors import LogFormatError

Signature = tuple[tuple[str, str], ...]  # (dotted field name, type), in serialization order

_MAX_DEPTH = 16  # nested message types; a definition nesting deeper is taken as broken
_MAX_TEXT = 256 * 1024  # bytes; JointState's with rosbag2's comments is about 2 kB, Odometry's 8 kB
_NUMBER = frozenset(
    ("float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64")
)


def _base(type_str: str) -> tuple[str, bool]:
    """(element type, is an array) of a primitive field's type string: ``float64[<=9]`` -> float64."""
    head, bracket, _ = type_str.partition("[")
    return head.split("<=", 1)[0], bool(bracket)


def _numbers(t: str) -> bool:
    base, array = _base(t)
    return array and base in _NUMBER


def _number(t: str) -> bool:
    base, array = _base(t)
    return not array and base in _NUMBER


def _strings(t: str) -> bool:
    base, array = _base(t)
    return array and base == "string"


def _string(t: str) -> bool:
    base, array = _base(t)
    return not array and base == "string"


_XYZ = ("x", "y", "z")
#: the fields each kind's decoder reads (what the generic decoder's message must carry), with
#: what their type must be; other fields may come and go
REQUIRED: dict[str, tuple[tuple[str, Callable[[str], bool], str], ...]] = {
    S.ROS_JOINT_STATE: (
        ("name", _strings, "a list of strings"),
        ("position", _numbers, "a list of numbers"),
    ),
    S.ROS_ODOMETRY: tuple(
        (f"{part}.{k}", _number, "a number")
        for part, keys in (
            ("pose.pose.position", _XYZ),
            ("pose.pose.orientation", ("x", "y", "z", "w")),
            ("twist.twist.linear", _XYZ),
            ("twist.twist.angular", _XYZ),
        )
        for k in keys
    ),
    S.ROS_STRING: (("data", _string, "a string"),),
}
#: fields read when present: then of this type
OPTIONAL: dict[str, tuple[tuple[str, Callable[[str], bool], str], ...]] = {
    S.ROS_JOINT_STATE: (("velocity", _numbers, "a list of numbers"),),
}


def signature(schema_name: str, text: str) -> Signature:
    """The wire signature of ``schema_name`` as defined in ``text`` (a concatenated ROS 2 message
    definition, as rosbag2 stores it). Raises ValueError naming what is wrong with it."""
    defs: dict[str, MessageSpecification] = {
        "builtin_interfaces/Time": TimeDefinition,  # as the generic decoder: these two are built in
        "builtin_interfaces/Duration": TimeDefinition,
    }

    def keep(name: str, short: str, spec: MessageSpecification) -> None:
        defs[name] = defs[short] = spec

    # the vendored rosidl parser prints its complaints to stderr before raising them
    with contextlib.redirect_stderr(io.StringIO()):
        try:
            _for_each_msgdef(schema_name, text, keep)
        except Exception as exc:  # rosidl's parser raises many types on arbitrary text
            raise ValueError(f"{type(exc).__name__}: {exc}") from None
    main = defs.get(schema_name)
    if main is None:
        raise ValueError(f"it does not define {schema_name}")
    out: list[tuple[str, str]] = []
    _flatten(main, defs, "", 0, out)
    return tuple(out)


def _flatten(
    spec: MessageSpecification,
    defs: dict[str, MessageSpecification],
    prefix: str,
    depth: int,
    out: list[tuple[str, str]],
) -> None:
    if depth > _MAX_DEPTH:
        raise ValueError(f"its types nest more than {_MAX_DEPTH} deep (a type that contains itself?)")
    if not spec.fields:
        out.append((prefix + "(empty)", "uint8"))  # ROS 2 serializes an empty message as one byte
    for field in spec.fields:
        ftype: Type = field.type
        name = prefix + field.name
        if ftype.is_primitive_type():
            out.append((name, str(ftype)))
            continue
        full = f"{ftype.pkg_name}/{ftype.type}"
        nested = defs.get(full)
        if nested is None:
            raise ValueError(f"field '{name}' is of type {full}, which it does not define")
        if ftype.is_array:  # a sequence of messages: its element's signature, as one entry
            inner: list[tuple[str, str]] = []
            _flatten(nested, defs, "", depth + 1, inner)
            out.append((name, f"{ftype!s}{inner}"))
        else:
            _flatten(nested, defs, name + ".", depth + 1, out)


@lru_cache(maxsize=64)
def _standard(schema_name: str) -> Signature:
    return signature(schema_name, S.ROS_MSGDEFS[schema_name])


@lru_cache(maxsize=64)  # at most 64 x _MAX_TEXT bytes held
def _checked(schema_name: str, data: bytes) -> Signature | str:
    """The signature, or why ``data`` is no definition of ``schema_name`` (cached: a file declares
    the same schema on many channels, and uploads of one robot repeat it)."""
    if not data.strip():
        return "the schema record is empty"
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return "it is not text"
    try:
        return signature(schema_name, text)
    except ValueError as exc:
        return str(exc)


def check_definition(topic: str, schema_name: str, data: bytes) -> tuple[str, ...] | None:
    """How the fast readers may read the channel's messages, None if they may not: for a
    definition that is the standard one, ``()``; for a JointState, the order of its fields after
    the header (``cdr_fast.JOINT_FIELDS`` when standard; another order of those same fields, each
    of the same type, is read alike: a field's bytes depend only on its type and place). Raises
    LogFormatError if it is no message definition, or lacks a field PRISM reads."""
    if len(data) > _MAX_TEXT:  # checked before the cache, which keeps what it is given
        got: Signature | str = f"it is {len(data)} bytes; a definition with its dependencies is a few kB"
    else:
        got = _checked(schema_name, bytes(data))
    if isinstance(got, str):
        raise LogFormatError(
            f"channel {topic}: its schema '{schema_name}' is not a ROS 2 message definition ({got[:300]})"
        )
    fields = dict(got)
    for name, ok, what in REQUIRED.get(schema_name, ()):
        if name not in fields or not ok(fields[name]):
            declared = ", ".join(n for n, _ in got[:20])
            found = f" (it is {fields[name]})" if name in fields else ""
            raise LogFormatError(
                f"channel {topic}: the file's definition of {schema_name} has no field '{name}' "
                f"of {what}{found}; it declares: {declared or 'nothing'}"
            )
    for name, ok, what in OPTIONAL.get(schema_name, ()):
        if name in fields and not ok(fields[name]):
            raise LogFormatError(
                f"channel {topic}: in the file's definition of {schema_name}, '{name}' is "
                f"{fields[name]}, not {what}"
            )
    if schema_name not in S.ROS_MSGDEFS:
        return None
    standard = _standard(schema_name)
    if schema_name == S.ROS_JOINT_STATE:
        return _joint_order(got, standard)
    return () if got == standard else None


def _joint_order(got: Signature, standard: Signature) -> tuple[str, ...] | None:
    """The fields after the header, if they are the standard ones in some order (the header
    first: the batch reader takes the stamp from its place)."""
    head = len(standard) - len(JOINT_FIELDS)
    if got[:head] != standard[:head] or sorted(got[head:]) != sorted(standard[head:]):
        return None
    return tuple(name for name, _ in got[head:])
