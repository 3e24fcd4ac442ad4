"""Strict YAML for human-written files (gates.yaml, column maps, scenarios, sensor specs).

A key given twice is an error (PyYAML keeps the last silently); errors name the file and line.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from pipeline.errors import RacepathError


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping (PyYAML keeps the last silently)."""


def _mapping_without_duplicates(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"key '{key}' given twice (first on line {seen[key] + 1})", key_node.start_mark
            )
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates)


def read_yaml(path: str | Path):
    """Parse a human-written YAML file; unreadable, invalid or duplicate-key files raise RacepathError."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise RacepathError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise RacepathError(f"{path}: {where}not valid YAML: {problem}") from None
