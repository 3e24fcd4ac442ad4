"""Strict YAML for human-written files (gates.yaml, column maps, scenarios, sensor specs, sidecars).

A key given twice is an error (PyYAML keeps the last silently); errors name the file and line.
The reader is bounded before any value is built, so that a hostile or broken file costs at
most a second: the file is at most ``MAX_BYTES``, UTF-8, nested at most ``MAX_DEPTH`` deep,
and its aliases expand to no more nodes than a file of ``MAX_BYTES`` could hold without them
(an alias "billion laughs" bomb is refused before it is expanded, not when an error message
prints it).
"""

from __future__ import annotations

import math
import re
import reprlib
from pathlib import Path

import yaml

from pipeline.errors import RacepathError

# The largest human-written file of the project is a gates.yaml: MAX_GATES (50) gates of ~200 bytes
# each with comments is ~10 kB; 64 kiB is six times that (measured: a 64 kiB gates.yaml parses in 0.7 s on
# a 2-core machine under a load of 19).
MAX_BYTES = 64 * 1024
# A node takes at least two bytes of a file without aliases (one character and a separator), so a
# document expanding to more nodes than this holds aliases that multiply it: refused.
MAX_NODES = MAX_BYTES // 2
MAX_DEPTH = 64  # the deepest contract (a camera's K inside a sidecar) nests 4 levels

_BaseLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser when PyYAML has it


class _StrictLoader(_BaseLoader):
    """SafeLoader that refuses a key given twice in one mapping (PyYAML keeps the last silently)."""


def _mapping_without_duplicates(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            first = seen.get(key)
        except TypeError:  # an unhashable key (a list or a mapping as a key)
            raise yaml.constructor.ConstructorError(
                None, None, "a key must be a plain value, not a list or a mapping", key_node.start_mark
            ) from None
        if first is not None:
            raise yaml.constructor.ConstructorError(
                None, None, f"key '{key}' given twice (first on line {first + 1})", key_node.start_mark
            )
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates)

# YAML 1.1 (PyYAML) reads a float only with a dot and a signed exponent: ``1e6``, ``2e-1``, ``1.0e6`` and
# JSON's ``1e-05`` (what Python's json writes for 0.00001) were strings, refused as "must be a number, got
# str '1e6'".  YAML 1.2 and JSON read them as numbers: so do we (after the 1.1 float and int resolvers,
# which keep their own forms: ``1_000``, ``.5``, ``.inf``, base 60).
_FLOAT_12 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")
_StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _check_size(root: yaml.Node, where: str) -> None:
    """Refuse a node graph nested deeper than MAX_DEPTH or expanding (aliases followed) past MAX_NODES.

    Aliases make the composed graph a DAG that shares nodes; its expanded size is counted once per
    distinct node (memoised, iterative), so a bomb is measured in microseconds, never expanded."""
    expanded: dict[int, int] = {}
    stack = [(root, 0, False)]
    while stack:
        node, depth, done = stack.pop()
        if id(node) in expanded:
            continue
        kids = _children(node)
        if done:
            expanded[id(node)] = 1 + sum(expanded[id(k)] for k in kids)
            if expanded[id(node)] > MAX_NODES:
                raise RacepathError(f"{where}: aliases expand to more than {MAX_NODES} values: refused")
            continue
        if depth > MAX_DEPTH:
            raise RacepathError(f"{where}: nested deeper than {MAX_DEPTH} levels: refused")
        stack.append((node, depth, True))
        stack.extend((k, depth + 1, False) for k in kids if id(k) not in expanded)


def brief(value) -> str:
    """A value of a file as an error message shows it: its repr, cut short (a list of 30 000 gates is not)."""
    return reprlib.repr(value)


def finite_number(value) -> float | None:
    """A YAML number as a float, or None for anything else: a bool, text, NaN, +-inf, an int past float range."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:  # an integer of 400 digits
        return None
    return number if math.isfinite(number) else None


def read_yaml(path: str | Path):
    """Parse a human-written YAML file; unreadable, invalid or duplicate-key files raise RacepathError."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise RacepathError(f"{path}: {size} bytes, larger than any such file can be ({MAX_BYTES} bytes)")
        data = path.read_bytes()
    except OSError as exc:
        raise RacepathError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise RacepathError(f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})") from None
    return _parse(text, str(path))


def _parse(text: str, where: str):
    loader = _StrictLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_size(node, where)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f"line {mark.line + 1}: " if mark is not None else ""
        if isinstance(exc, yaml.reader.ReaderError):  # a character YAML does not allow (NUL, controls)
            at = f"character {exc.position + 1}: "
        problem = (getattr(exc, "problem", None) or str(exc)).splitlines()[0]
        raise RacepathError(f"{where}: {at}not valid YAML: {problem}") from None
    except RecursionError:  # a recursive alias (an anchor inside itself)
        raise RacepathError(f"{where}: not valid YAML: a recursive alias") from None
    finally:
        loader.dispose()
