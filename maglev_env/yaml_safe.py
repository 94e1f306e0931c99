"""YAML read safely and strictly: ``yaml.SafeLoader`` that refuses a mapping with the same key twice.

PyYAML keeps the last of two equal keys silently, so a configuration edited by hand (``kp: 1`` ... ``kp: 2``) would
run with a value its author may not see. ``safe_load`` raises a ``yaml.constructor.ConstructorError`` (a
``yaml.YAMLError`` whose mark is the second key's line and column, and whose stream name is the file's, for a
file handle) naming the key and the line of its first occurrence. Merge keys (``<<``) may be overridden as YAML
allows.
"""
from __future__ import annotations

import yaml
from yaml.constructor import ConstructorError

_MERGE = "tag:yaml.org,2002:merge"


class UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping holding one key twice."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE:
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: SafeLoader refuses it itself
                    continue
                if first is not None:
                    raise ConstructorError("while constructing a mapping", node.start_mark,
                                           f"found duplicate key {key!r} (first on line {first})",
                                           key_node.start_mark)
                seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def safe_load(stream):
    """``yaml.safe_load`` that refuses duplicate keys (``UniqueKeyLoader``)."""
    return yaml.load(stream, Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
