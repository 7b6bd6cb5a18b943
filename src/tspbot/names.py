"""Names are data: one check for every user-given name, and the forms each output format needs.

Pen, arm, cell, palette and layer names come from files users write (palette and cell TOML,
drawing.json). They end up in G-code comments, URScript, SVG/HTML, CSV headers and file names, so
every name is checked once where it is read (:func:`check_name`) and every writer still puts it in
its own safe form (:func:`slug` for file names, :func:`comment_text` for one-line comments,
:func:`script_string` for a quoted string literal). A name can therefore never become a command, a
path or broken markup, whichever of the two defences a future change forgets.
"""

from __future__ import annotations

import re
import unicodedata
from typing import Any

from tspbot.errors import ParameterError

__all__ = ["MAX_NAME_LENGTH", "check_name", "comment_text", "script_string", "slug", "unique_slugs"]

#: Longest accepted name, in characters.
MAX_NAME_LENGTH = 64

# Unicode categories refused in names: controls, format characters (bidi overrides, zero-width),
# surrogates, private use, unassigned, and line/paragraph separators.
_BAD_CATEGORIES = {"Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"}


def check_name(value: Any, what: str = "name") -> str:
    """Return ``value`` if it is an acceptable name, else raise :class:`ParameterError`.

    A name is a string of 1 to :data:`MAX_NAME_LENGTH` printable characters (letters, digits,
    punctuation and inner spaces), with no control or invisible format characters and no leading or
    trailing whitespace.

    Parameters
    ----------
    value : object
        The name as read from a file or an option.
    what : str
        What is named, for the message (``"pen"``, ``"arm"``, ...).
    """
    if not isinstance(value, str):
        raise ParameterError(f"{what} name must be text, got {type(value).__name__} {value!r}")
    if not value:
        raise ParameterError(f"{what} name is empty; give it a name such as 'black'")
    if len(value) > MAX_NAME_LENGTH:
        raise ParameterError(f"{what} name {value[:20]!r}... is {len(value)} characters long; "
                             f"use at most {MAX_NAME_LENGTH}")
    for ch in value:
        if unicodedata.category(ch) in _BAD_CATEGORIES:
            raise ParameterError(f"{what} name {value!r} contains the control or invisible character "
                                 f"U+{ord(ch):04X}; use printable characters only")
    if value != value.strip():
        raise ParameterError(f"{what} name {value!r} starts or ends with whitespace; remove it")
    return value


def slug(value: str, fallback: str = "x") -> str:
    """A file-name stem for ``value``: ASCII letters, digits, ``.``, ``_`` and ``-`` only.

    Never empty, never starting with a dot (no hidden files, no ``..``), at most 48 characters.
    """
    ascii_ = unicodedata.normalize("NFKD", str(value)).encode("ascii", "ignore").decode("ascii")
    s = re.sub(r"[^A-Za-z0-9._-]+", "-", ascii_).strip("-.")
    s = re.sub(r"\.{2,}", ".", s)[:48].strip("-.")
    return s or fallback


def unique_slugs(values: list[str], fallback: str = "x") -> list[str]:
    """:func:`slug` of each value, with ``-2``, ``-3``... added where two names give the same slug."""
    out: list[str] = []
    seen: set[str] = set()
    for v in values:
        base = slug(v, fallback)
        s, k = base, 2
        while s.lower() in seen:  # also distinct on case-insensitive file systems
            s, k = f"{base}-{k}", k + 1
        seen.add(s.lower())
        out.append(s)
    return out


def comment_text(value: str) -> str:
    """``value`` safe inside a one-line comment of G-code, URScript or CSV.

    Printable ASCII only; characters that end or nest a comment in some dialect (``(``, ``)``, ``;``,
    ``#``, ``%``) and quotes become ``_``; anything else outside ASCII becomes ``?``.
    """
    out = []
    for ch in str(value):
        if ch in "();#%\"'\\":
            out.append("_")
        elif " " <= ch <= "~":
            out.append(ch)
        else:
            out.append("?")
    return "".join(out)


def script_string(value: str) -> str:
    """A double-quoted URScript string literal holding ``value`` (URScript strings have no escapes,
    so quotes and backslashes are replaced rather than escaped)."""
    return '"' + comment_text(value) + '"'
