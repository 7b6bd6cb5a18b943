"""Atomic file output: a file is either written whole or not at all.

Everything that writes user-visible files goes through these helpers, so that an interrupted or failed
run never leaves a half-written output behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

__all__ = [
    "MANIFEST",
    "atomic_dir",
    "atomic_open",
    "claim_output",
    "clean_stale_parts",
    "output_dir",
    "read_npz",
    "write_bytes",
    "write_json",
    "write_text",
]


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# Read once at import: os.umask can only be read by setting it, which would race with threads.
_UMASK = _read_umask()


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it onto ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".part", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs get the usual permissions
    try:
        with open(tmp, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            # a failed write() names no file: say which output it was
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically and return the path."""
    with atomic_open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    return Path(path)


def read_npz(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Every array of the ``.npz`` archive at ``path``, read without pickles.

    The file is opened here and closed whatever happens: ``np.load`` leaves its own handle open when
    the archive is damaged. Raises ``OSError``, ``ValueError`` (also for data that is not an
    ``.npz`` archive), ``EOFError`` or ``zipfile.BadZipFile``, for the caller to word.
    """
    import numpy as np

    with open(path, "rb") as fh:
        z = np.load(fh, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError(f"{os.fspath(path)} is not an .npz archive")
        with z:
            return {k: z[k] for k in z.files}


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot serialise {type(obj).__name__} to JSON")


def write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2) -> Path:
    """Serialise ``obj`` (numpy scalars and arrays allowed) to JSON atomically."""
    return write_text(path, json.dumps(obj, indent=indent, default=_json_default) + "\n")


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Build a directory in a hidden staging folder and move it onto ``path`` when the block succeeds.

    The yielded directory already has ``path``'s name (tools such as ROS 2 bag writers name files
    after their directory). An existing directory at ``path`` is replaced only after the new one is
    complete; on failure nothing at ``path`` changes and the staging folder is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".part", dir=path.parent))
    os.chmod(stage, 0o777 & ~_UMASK)
    tmp = stage / path.name
    tmp.mkdir(mode=0o777 & ~_UMASK)
    try:
        yield tmp
        if path.exists():
            old = stage / ".old"
            os.replace(path, old)
            os.replace(tmp, path)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


# --- output folders a run owns ------------------------------------------------------------------

#: The file in an output folder that lists what tspbot wrote there (paths relative to the folder).
MANIFEST = ".tspbot-manifest.json"
#: Entries of an output folder that are tspbot's own besides the listed outputs.
_OWN_ENTRIES = {MANIFEST, ".cache"}
# Staging and temporary files carry the writing process's id: ".<name>.<pid>.<random>.part".
_PART = re.compile(r"^\..+\.(\d+)\.[^.]+\.part$")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # someone else's process: not ours to judge
    return True


def clean_stale_parts(directory: str | os.PathLike[str]) -> list[str]:
    """Remove staging folders and temporary files left in ``directory`` by killed runs.

    Only entries named as this module names them, whose writing process no longer exists, are
    removed (a concurrent run's staging is left alone). Returns the names removed.
    """
    d = Path(directory)
    removed: list[str] = []
    try:
        names = os.listdir(d)
    except OSError:
        return removed
    for name in names:
        m = _PART.match(name)
        if m is None or _alive(int(m.group(1))):
            continue
        p = d / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                p.unlink()
        removed.append(name)
    return removed


def _read_manifest(folder: Path) -> dict[str, Any] | None:
    p = folder / MANIFEST
    if not p.is_file():
        return None
    try:
        m = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(m, dict) or m.get("tool") != "tspbot" or not isinstance(m.get("files"), list) \
            or not all(isinstance(f, str) for f in m["files"]):
        return None
    # Never trust a listed path that leaves the folder.
    m["files"] = [f for f in m["files"] if _inside(f)]
    return m


def _inside(rel: str) -> bool:
    parts = Path(rel).parts
    return bool(parts) and not Path(rel).is_absolute() and ".." not in parts


def _adopt_legacy(out: Path, kind: str, legacy: tuple[str, ...]) -> dict[str, Any] | None:
    """A manifest for a folder written by a tspbot run of ``kind`` from before manifests, or None."""
    try:
        rep = json.loads((out / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rep, dict) or "version" not in rep or ((kind == "plan") != ("plan" in rep)):
        return None
    files = []
    for name in legacy:
        p = out / name
        if p.is_file() and not p.is_symlink():
            files.append(name)
        elif p.is_dir() and not p.is_symlink():
            files += [q.relative_to(out).as_posix() for q in p.rglob("*") if q.is_file()]
    m = _manifest(kind, sorted(files))
    write_json(out / MANIFEST, m)
    return m


def _first_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def claim_output(path: str | os.PathLike[str], kind: str, *, force: bool = False,
                 protect: tuple[str | os.PathLike[str], ...] = (),
                 legacy: tuple[str, ...] = (), outputs: tuple[str, ...] = (),
                 protect_files: tuple[str | os.PathLike[str], ...] = ()) -> Path:
    """Check, before any work, that a run of ``kind`` may write its outputs into folder ``path``.

    A run may write into a new or empty folder, or into one whose manifest says tspbot wrote it
    (outputs of the same ``kind``). A non-empty folder without a manifest is refused unless
    ``force``; even then only files the run writes are touched, never one it did not write. Stale
    staging from killed runs is removed. ``protect`` lists folders the outputs must not go into
    (e.g. the art folder a plan is made from). ``legacy`` names the outputs a run of ``kind`` wrote
    before manifests existed: a folder holding such a run's ``report.json`` is adopted (a manifest
    listing those outputs is written) instead of refused. ``outputs`` are the names the run will
    write: one that exists and is not tspbot's, or is one of ``protect_files``, is refused now.

    Raises
    ------
    OutputError
        Naming the folder and what to do.
    """
    from tspbot.errors import OutputError

    out = Path(path)
    shown = str(path)
    anc = _first_existing(out.absolute())
    if not anc.is_dir():
        raise OutputError(f"cannot write to {shown}: {anc} is a file, not a folder; choose a folder path")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write to {shown}: {anc} is read-only for this user; choose another "
                          "folder")
    for p in protect:
        if out.exists() and Path(p).exists() and os.path.samefile(out, p):
            raise OutputError(f"{shown} is the input folder {p}; write the {kind} outputs to a folder of "
                              "their own")
    if not out.exists():
        return out
    clean_stale_parts(out)
    manifest = _read_manifest(out)
    if manifest is None and legacy:
        manifest = _adopt_legacy(out, kind, legacy)
    if manifest is not None and manifest.get("kind") != kind:
        raise OutputError(f"{shown} holds tspbot {manifest.get('kind')} outputs; write the {kind} "
                          "outputs to a folder of their own")
    if manifest is None:
        others = sorted(n for n in os.listdir(out) if n not in _OWN_ENTRIES and n != ".staging")
        if others and not force:
            listed = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
            raise OutputError(f"{shown} is not empty and was not written by tspbot ({listed}); choose a "
                              "new or empty folder, or pass --force to write beside those files (they "
                              "are never changed or deleted)")
    owned = set((manifest or {}).get("files", []))
    guarded = {os.path.realpath(p) for p in protect_files}
    for name in outputs:
        if _blocked(out, name, owned, guarded):
            raise OutputError(f"{shown}: would overwrite {name}, which tspbot did not write; move it "
                              "away or choose another folder")
    return out


def _blocked(out: Path, rel: str, owned: set[str], guarded: set[str]) -> bool:
    """Whether writing ``rel`` into ``out`` would replace something not ours: a file outside the
    manifest, a folder, a link, or a path through one. An input (``guarded``) there is refused at once."""
    from tspbot.errors import OutputError

    target = out / rel
    parents = [out / q for q in Path(rel).parents if str(q) != "."]
    if any(q.is_symlink() or (q.exists() and not q.is_dir()) for q in parents):
        return True
    if os.path.realpath(target) in guarded:
        raise OutputError(f"the input {target} is where this run writes its {rel}; move the input or "
                          "choose another output folder")
    return (target.exists() or target.is_symlink()) and (
        rel not in owned or not target.is_file() or target.is_symlink())


@contextlib.contextmanager
def output_dir(path: str | os.PathLike[str], kind: str, *, force: bool = False,
               protect: tuple[str | os.PathLike[str], ...] = (),
               protect_files: tuple[str | os.PathLike[str], ...] = (),
               last: tuple[str, ...] = ("report.json",),
               legacy: tuple[str, ...] = ()) -> Iterator[Path]:
    """Stage a run's outputs and move them into folder ``path`` when the block succeeds.

    The yielded staging folder lies inside ``path`` (same file system: the final moves are renames
    and need no space). On success every staged file replaces its namesake, the files ``last`` are
    moved last (a completeness mark), outputs of the previous run that this one did not write are
    deleted, and the manifest lists exactly the new files. A staged file whose target exists but was
    not written by tspbot, or is one of ``protect_files`` (the input image), stops the commit with
    :class:`OutputError` before anything moves. On any failure the previous outputs stay as they were.
    """
    from tspbot.errors import OutputError

    out = claim_output(path, kind, force=force, protect=protect, legacy=legacy)
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".tspbot-{kind}.{os.getpid()}.", suffix=".part", dir=out))
    os.chmod(stage, 0o777 & ~_UMASK)
    try:
        yield stage
        old = set((_read_manifest(out) or {}).get("files", []))
        new = sorted(p.relative_to(stage).as_posix() for p in stage.rglob("*")
                     if p.is_file() or p.is_symlink())
        guarded = {os.path.realpath(p) for p in protect_files}
        conflicts = [rel for rel in new if _blocked(out, rel, old, guarded)]
        if conflicts:
            listed = ", ".join(conflicts[:5]) + (", ..." if len(conflicts) > 5 else "")
            raise OutputError(f"{path}: would overwrite file(s) tspbot did not write ({listed}); move "
                              "them away or choose another folder")
        # Ownership first (a crash mid-commit must not orphan files), then the moves.
        write_json(out / MANIFEST, _manifest(kind, sorted(old | set(new))))
        for rel in last:
            if rel in old:
                (out / rel).unlink(missing_ok=True)
        for rel in sorted(new, key=lambda r: r in last):
            target = out / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(stage / rel, target)
        for rel in sorted(old - set(new)):
            target = out / rel
            if target.is_file() and not target.is_symlink():
                target.unlink()
            for q in Path(rel).parents:  # folders the stale outputs leave empty
                if str(q) == ".":
                    break
                with contextlib.suppress(OSError):
                    (out / q).rmdir()
        write_json(out / MANIFEST, _manifest(kind, new))
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _manifest(kind: str, files: list[str]) -> dict[str, Any]:
    from tspbot._version import __version__

    return {"tool": "tspbot", "version": __version__, "kind": kind, "files": files}
