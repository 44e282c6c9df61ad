"""YAML files in and out (ruamel): one mapping per file, errors as one line naming the file."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any


def read_yaml_mapping(path: Path, what: str = "calibration file", expected: str = "a YAML mapping") -> dict[str, Any]:
    """The mapping a YAML file holds; a missing, unreadable, non-UTF-8 or malformed file is an InputError."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    from tofnav_cli.errors import InputError, read_input

    raw = read_input(path, what, "YAML")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        found = " (UTF-16, by its byte order mark)" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise InputError(f"{path}: not UTF-8 text{found} at byte {exc.start}; expected a UTF-8 YAML file") from exc
    try:
        data = YAML(typ="safe", pure=True).load(io.StringIO(text))
    except YAMLError as exc:
        raise InputError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected {expected}")
    return data


def dump_yaml(mapping: dict[str, Any], header: str | None = None) -> str:
    """A mapping as YAML text in the given key order; ``header`` becomes a leading comment."""
    from ruamel.yaml import YAML
    from ruamel.yaml.comments import CommentedMap

    document = CommentedMap(mapping)
    if header:
        document.yaml_set_start_comment(header)
    yaml = YAML(typ="rt")
    yaml.width = 4096
    buffer = io.StringIO()
    yaml.dump(document, buffer)
    return buffer.getvalue()
