"""YAML as the project reads it, and values as its error messages show them.

Every YAML the project reads (parameter files, Monte Carlo specs, ``-p`` values, the documents
in a bag) goes through ``load_yaml``: safe tags only (libyaml's loader), no aliases. rcl refuses
aliases in a parameter file too ("Will not support aliasing"); a 449-byte file of nested aliases
expands to 9⁹ strings, and walking it (a validator's message, a copy into a new file) took 1.7 GB
in 25 s. Values in messages go through ``brief``: one line, at most ``BRIEF_CHARS``.
"""

from __future__ import annotations

import reprlib
from typing import IO, Any

import yaml

_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's, ~10× faster; the same safe tags
BRIEF_CHARS = 80
"""The longest value an error message shows (the rest elided with ``…``)."""


class AliasRefused(yaml.YAMLError):
    """A YAML text holds an alias (``*name``)."""


def load_yaml(source: str | bytes | IO[str]) -> Any:
    """The YAML document in ``source``, with the safe tags; an alias is refused before anything is built.

    Raises:
        AliasRefused: ``line N: a YAML alias (*name): …`` (a ``yaml.YAMLError``).
        yaml.YAMLError: on text that is not YAML.
    """
    text = source if isinstance(source, (str, bytes)) else source.read()
    for event in yaml.parse(text, Loader=_LOADER):
        if isinstance(event, yaml.AliasEvent):
            line = "?" if event.start_mark is None else event.start_mark.line + 1
            raise AliasRefused(f"line {line}: a YAML alias (*{event.anchor}): aliases are "
                               "not read (rcl refuses them in a parameter file too); write the value out")
    return yaml.load(text, Loader=_LOADER)  # noqa: S506 - a safe loader


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 8, 8, 4
_REPR.maxstring = _REPR.maxother = BRIEF_CHARS


def brief(value: object) -> str:
    """``repr(value)`` on one line of at most ``BRIEF_CHARS`` characters (nested and long values elided)."""
    shown = " ".join(_REPR.repr(value).split())
    return shown if len(shown) <= BRIEF_CHARS else shown[:BRIEF_CHARS - 1] + "…"
