"""Files: atomic writes, and reading input files with one kind of error.

Writes go to a temporary file in the same folder, are flushed and fsynced, then renamed
over the target (``os.replace`` is atomic on POSIX and Windows), so an interrupted run
never leaves a half-written file that a later stage or a ground station would trust.

Reads of files a user gives (missions, CSV, GeoJSON, plan folders, flight logs) go
through :func:`read_text`, whose failures are one :class:`InputFileError` with a reason an
operator can act on, and :func:`read_json`, which turns every failure into a
:class:`~sprayplan.errors.MissionError` naming the file, the key and what to do.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from sprayplan.errors import MissionError, Problem


@contextmanager
def atomic_open(path: Path, mode: str = "w", newline: str | None = "\n") -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path`` for writing; rename it over ``path`` on success.

    On an exception the temporary file is removed and ``path`` is left untouched.
    Text mode writes LF line endings unless ``newline`` says otherwise.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        tmp.chmod(0o666 & ~_umask())  # mkstemp makes 0600; give what open() would
        if "b" in mode:
            handle: IO[Any] = os.fdopen(fd, mode)
        else:
            handle = os.fdopen(fd, mode, encoding="utf-8", newline=newline)
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def folder_swapped_in(target: Path) -> Iterator[Path]:
    """A new folder to fill, which replaces ``target`` whole when the block ends without
    an error (removed if it fails): a reader, or a kill at any moment, sees the old set of
    files or the new one, never a mix. Entries of ``target`` that the block did not write
    (an operator's notes, a flight log) are carried over."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fresh = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.new-"))
    try:
        yield fresh
    except BaseException:
        shutil.rmtree(fresh, ignore_errors=True)
        raise
    fresh.chmod(0o777 & ~_umask())
    if not target.exists():
        fresh.rename(target)
        return
    written = {entry.name for entry in fresh.iterdir()}
    for entry in target.iterdir():
        if entry.name not in written:
            entry.rename(fresh / entry.name)
    old = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.old-"))
    target.rename(old / target.name)
    fresh.rename(target)
    shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8, LF) to ``path`` atomically."""
    with atomic_open(path) as handle:
        handle.write(text)


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as handle:
        handle.write(data)


def json_bytes(data: Any) -> bytes:
    """Indented, key-sorted JSON with a final newline (byte-stable for equal input)."""
    return (json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as :func:`json_bytes` atomically."""
    write_bytes_atomic(path, json_bytes(data))


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class InputFileError(Exception):
    """An input file cannot be read; the message says why in an operator's words."""


#: The most an input file may hold (bytes): a field of 100 ha with 100 000 infected points
#: is under 5 MB of CSV; anything past this is not a mission's data.
MAX_INPUT_BYTES = 64 * 1024 * 1024


def read_text(path: Path, kind: str = "text") -> str:
    """The UTF-8 text of an input file; :class:`InputFileError` saying why not.

    Only regular files are read (a device such as ``/dev/zero`` never ends, a pipe may
    never answer), and at most :data:`MAX_INPUT_BYTES`; nothing of the contents goes into
    the reason."""
    try:
        info = Path(path).stat()
    except ValueError as exc:  # a NUL character
        raise InputFileError("the path has a NUL character; give a plain file name") from exc
    except FileNotFoundError as exc:
        raise InputFileError("file not found") from exc
    except OSError as exc:
        raise InputFileError(f"cannot be read ({exc.strerror}); check the path") from exc
    if stat.S_ISDIR(info.st_mode):
        raise InputFileError(f"is a folder; give the {kind} file")
    if not stat.S_ISREG(info.st_mode):
        raise InputFileError(
            f"is not a regular file (a device, pipe or socket); give the {kind} file"
        )
    too_big = InputFileError(
        f"holds more than {MAX_INPUT_BYTES // (1024 * 1024)} MB, more than any {kind} input "
        "sprayplan reads; give the right file, or split the field"
    )
    if info.st_size > MAX_INPUT_BYTES:
        raise too_big
    try:
        with Path(path).open("rb") as handle:
            data = handle.read(MAX_INPUT_BYTES + 1)
    except OSError as exc:
        raise InputFileError(f"cannot be read ({exc.strerror}); check the path") from exc
    if len(data) > MAX_INPUT_BYTES:
        raise too_big
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(
            f"is not UTF-8 text (byte {exc.start + 1}); save it as UTF-8 {kind}"
        ) from exc


def parse_json(text: str, path: Path, key_path: str, what_to_do: str) -> Any:
    """``text`` (the contents of ``path``) parsed as JSON; a MissionError at the line where
    the parser stopped, saying ``what_to_do``."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(
            [Problem(path, exc.lineno, key_path, f"not valid JSON ({exc.msg}); {what_to_do}")]
        ) from exc
    except RecursionError as exc:
        raise MissionError(
            [Problem(path, None, key_path, f"nested too deep to be data; {what_to_do}")]
        ) from exc


def read_json(path: Path, key_path: str, what_to_do: str) -> Any:
    """The parsed JSON of ``path``; a MissionError naming the file, ``key_path`` and
    ``what_to_do`` when it cannot be read or parsed."""
    try:
        text = read_text(path, "JSON")
    except InputFileError as exc:
        raise MissionError([Problem(path, None, key_path, f"{exc}; {what_to_do}")]) from exc
    return parse_json(text, path, key_path, what_to_do)
