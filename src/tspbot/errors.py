"""Errors that carry a message meant for the user.

Every error the CLI shows as one line derives from :class:`TspBotError`. Library code raises the most
specific subclass with a message that says what is wrong and what to do about it.
"""

from __future__ import annotations

import errno

__all__ = [
    "IKError",
    "InputError",
    "OutputError",
    "ParameterError",
    "ReachabilityError",
    "TspBotError",
    "ValidationError",
    "os_error_message",
]


class TspBotError(Exception):
    """Base class of every error with a user-facing message."""


class InputError(TspBotError):
    """An input file (image, palette, cell, drawing, TSPLIB instance) cannot be used."""


class ParameterError(TspBotError, ValueError):
    """An option or parameter value is impossible (negative points, zero canvas, ...)."""


class ReachabilityError(TspBotError):
    """The requested canvas or pose lies outside what the robot(s) can reach."""


class IKError(TspBotError):
    """Inverse kinematics found no continuous solution; the message says where."""


class ValidationError(TspBotError):
    """A motion plan breaks a limit or a tolerance; nothing is exported."""


class OutputError(TspBotError):
    """An output cannot be written where asked (a folder tspbot does not own, a read-only place)."""


#: What an operating-system error means for the user, by errno.
_OS_HINTS = {
    errno.ENOSPC: "no space left on the device; free some space and rerun (earlier outputs are kept)",
    errno.EDQUOT: "disk quota exceeded; free some space and rerun (earlier outputs are kept)",
    errno.EFBIG: "the file is larger than this file system or user may write",
    errno.EROFS: "the file system is read-only; write to another folder",
    errno.EACCES: "permission denied; write to a folder you own",
    errno.EPERM: "operation not permitted; write to a folder you own",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "it is a folder, not a file",
    errno.ENAMETOOLONG: "the name is too long for the file system",
    errno.ENOENT: "no such file or folder",
    errno.EEXIST: "it already exists",
    errno.EXDEV: "it is on another file system",
}


def os_error_message(exc: OSError) -> str:
    """One line for an operating-system error: the path and what it means."""
    where = exc.filename if exc.filename is not None else ""
    if exc.filename2 is not None:
        where = f"{where} -> {exc.filename2}"
    hint = _OS_HINTS.get(exc.errno or -1, exc.strerror or type(exc).__name__)
    return f"{where}: {hint}" if where else f"{hint} ({exc})"
