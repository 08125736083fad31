"""Files in and out: bounded reads, strict JSON text, atomic writes, output checks.

The one place where comet-opt touches the file system for its inputs and outputs:

* :func:`read_bounded` reads at most a size cap (a ``/dev/zero`` or a huge file is refused
  after ``limit + 1`` bytes, never read until memory runs out);
* :func:`json_text` is the only JSON writer: strict JSON (``allow_nan=False``), with the
  non-finite floats that summaries may hold (an undefined ratio) written as ``null``;
* :func:`atomic_write` writes a file beside its target and renames it into place, mode
  ``0644`` (readable by all, like any output of a command), so a reader never sees half a
  file; :func:`write_json` and :func:`write_text` are its JSON and text forms;
* :class:`AtomicDir`: a whole output folder written the same way (a temporary folder beside
  it, renamed into place at the end);
* :func:`check_output_dir` / :func:`check_output_file`: commands call them on ``--out`` (and
  friends) *before* computing, so an unwritable destination is an input error, not a
  failure after the work.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .errors import InputError, UsageError

__all__ = ["FILE_MODE", "read_bounded", "json_text", "atomic_write", "write_json",
           "write_text", "AtomicDir", "check_output_dir", "check_output_file"]

#: Mode of every file comet-opt writes (before the umask applies).
FILE_MODE = 0o644


def _umask() -> int:
    """The process umask, read without changing it where Linux shows it (no race with other
    threads creating files), else by setting and restoring it."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def read_bounded(path: str | os.PathLike, limit: int) -> bytes:
    """The bytes of ``path`` (``-``: standard input), refusing more than ``limit`` bytes.

    Raises
    ------
    InputError
        Naming the file when it cannot be read or is larger than ``limit``.
    """
    name = str(path)
    try:
        if name == "-":
            data = sys.stdin.buffer.read(limit + 1)
        else:
            with open(path, "rb") as fh:
                data = fh.read(limit + 1)
    except OSError as exc:
        raise InputError(f"{name}: cannot read ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise InputError(f"{name}: larger than the limit of {limit} bytes")
    return data


def _finite_or_null(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_null(v) for v in obj]
    return obj


def json_text(obj: Any, indent: int | None = None) -> str:
    """``obj`` as strict JSON: never ``NaN`` or ``Infinity`` (non-finite floats become null).

    numpy scalars and arrays are written as numbers and lists.
    """
    def default(o: Any) -> Any:
        import numpy as np

        if isinstance(o, np.ndarray):
            return _finite_or_null(o.tolist())
        if isinstance(o, np.generic):
            return _finite_or_null(o.item())
        if isinstance(o, Path):
            return str(o)
        raise TypeError(f"cannot write {type(o).__name__} as JSON")

    return json.dumps(_finite_or_null(obj), indent=indent, allow_nan=False, default=default)


def atomic_write(path: str | os.PathLike, content: str | bytes | Callable[[str], Any]) -> Path:
    """Write ``path`` atomically with mode :data:`FILE_MODE`; returns the path.

    ``content`` is text (UTF-8), bytes, or a callable that writes the file whose name it is
    given (for writers that want a file name, such as ``savefig``; the temporary name ends
    with the target's suffix so that the format is detected). The folder is created. On any
    error the temporary file is removed and the target is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                               suffix=f".part{path.suffix}")
    try:
        if callable(content):
            os.close(fd)
            content(tmp)
        else:
            data = content.encode("utf-8") if isinstance(content, str) else bytes(content)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
        os.chmod(tmp, FILE_MODE & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


class AtomicDir:
    """An output folder written atomically: the files go to :attr:`tmp`, a temporary folder
    beside ``out``, which :meth:`commit` renames into place (replacing a previous ``out``) and
    :meth:`discard` removes, so an interrupted command leaves the previous outputs as they
    were. Whether an existing ``out`` may be replaced is the caller's check."""

    def __init__(self, out: str | os.PathLike) -> None:
        self.out = Path(out)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.", suffix=".tmp",
                                         dir=self.out.parent))
        self.tmp.chmod(0o755)

    def commit(self) -> None:
        """Move :attr:`tmp` into place as ``out``."""
        import shutil

        old = None
        if self.out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.", suffix=".old",
                                        dir=self.out.parent))
            old.rmdir()
            self.out.rename(old)
        self.tmp.rename(self.out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def discard(self) -> None:
        """Remove :attr:`tmp` and everything written to it."""
        import shutil

        shutil.rmtree(self.tmp, ignore_errors=True)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """:func:`atomic_write` of ``text``."""
    return atomic_write(path, text)


def write_json(path: str | os.PathLike, data: Any, indent: int | None = 1) -> Path:
    """:func:`atomic_write` of :func:`json_text` (strict JSON), with a final newline."""
    return atomic_write(path, json_text(data, indent) + "\n")


def check_output_dir(path: str | os.PathLike, option: str) -> Path:
    """Create the folder ``path`` if needed and check that files can be written there.

    Raises
    ------
    UsageError
        ``"{option}: ..."`` when the folder cannot be created or written.
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".comet-opt-write-check.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UsageError(f"{option}: cannot write to {out} ({exc.strerror or exc})") from None
    return out


def check_output_file(path: str | os.PathLike, option: str) -> Path:
    """Check that the file ``path`` can be written (its folder writable, not a folder)."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{option}: {p} is a folder, expected a file name")
    check_output_dir(p.parent if str(p.parent) else Path("."), option)
    return p
