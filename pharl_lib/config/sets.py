"""The command line's ``--set section.field=value``: :func:`parse_set` types a value like the field it
sets (booleans, numbers, lists, dicts and a dict's entries) and names the field when it cannot.
"""
from __future__ import annotations

import copy
import json
from typing import Any

from .sections import SECTIONS, Config, ConfigError, field_names, unknown_name


_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def _parse_value(text: str, default: Any, name: str, item: str) -> Any:
    """``text`` as the type of ``default`` (a field's default value); ConfigError naming ``name`` if it is not."""
    def bad(expected: str) -> ConfigError:
        return ConfigError(f"invalid config field '{name}' (--set {item}): expected {expected}, got {text!r}")

    def json_or_str(t: str) -> Any:
        try:
            return json.loads(t)
        except ValueError:
            return t

    if isinstance(default, bool):
        if text.strip().lower() not in _TRUE + _FALSE:
            raise bad("true or false")
        return text.strip().lower() in _TRUE
    if isinstance(default, int):
        try:
            return int(text)
        except ValueError:
            raise bad("an integer") from None
    if isinstance(default, float):
        try:
            return float(text)
        except ValueError:
            raise bad("a number") from None
    if isinstance(default, list):
        if text.strip().startswith("["):
            value = json_or_str(text)
            if not isinstance(value, list):
                raise bad("a JSON list or comma-separated values")
            return value
        return [json_or_str(v.strip()) for v in text.split(",") if v.strip()]
    if isinstance(default, dict):
        value = json_or_str(text)
        if not isinstance(value, dict):
            raise bad('a JSON object, e.g. {"key": value}')
        return value
    return text


def parse_set(item: str, cfg: Config | None = None) -> tuple[tuple[str, ...], Any]:
    """Parse one ``section.field=value`` (or ``section.field.key=value`` for a dict field such as
    ``simfall.counts.le2i=[3,3]``) into ``(path, value)``, the value typed like the field in ``cfg``.

    Booleans take true/false/1/0/yes/no; lists take JSON (``[0, 1]``) or comma-separated values
    (``simfall,le2i``); dicts and a dict's entries take JSON. Raises :class:`ConfigError` naming the
    field, and listing the allowed sections or fields when a name is unknown.
    """
    cfg = cfg or Config()
    key, sep, text = item.partition("=")
    path = tuple(p.strip() for p in key.split("."))
    if not sep or len(path) < 2 or not all(path):
        raise ConfigError(f"--set expects section.field=value, got {item!r}; sections: {', '.join(SECTIONS)}")
    sec_name, fname = path[0], path[1]
    if sec_name not in SECTIONS:
        raise unknown_name(sec_name, cfg)
    sec = getattr(cfg, sec_name)
    if fname not in field_names(sec):
        raise unknown_name(f"{sec_name}.{fname}", sec)
    default = getattr(sec, fname)
    name = ".".join(path)
    if len(path) == 2:
        return path, _parse_value(text, default, name, item)
    if len(path) == 3 and isinstance(default, dict):
        sample = next(iter(default.values()), "")
        if isinstance(sample, str):                    # e.g. data.roots.le2i=/data/le2i
            return path, text
        try:
            return path, json.loads(text)
        except ValueError:
            raise ConfigError(f"invalid config field '{name}' (--set {item}): expected JSON like "
                              f"{json.dumps(sample)}, got {text!r}") from None
    raise ConfigError(f"--set {item}: '{sec_name}.{fname}' is a {type(default).__name__}, not a dict; "
                      f"use --set {sec_name}.{fname}=value")


def set_field(cfg: Config, path: tuple[str, ...], value: Any) -> None:
    sec = getattr(cfg, path[0])
    if len(path) == 2:
        setattr(sec, path[1], copy.deepcopy(value))
    else:
        getattr(sec, path[1])[path[2]] = copy.deepcopy(value)

