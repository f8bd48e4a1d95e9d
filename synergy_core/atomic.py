"""Atomic file writing: nothing half-written is ever left under a final name.

Errors of the operating system while the file is made (a full disk, no permission, a
read-only file system, a file-size limit) are raised as :class:`OSError` naming the
final path, never the temporary one and never no path at all.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

_ATTEMPTS = 100


def _create_temporary(path: Path, suffix: str) -> Path:
    """Create an empty, new file beside ``path`` with the permissions of a plain open().

    The file is created with mode 0666 and the kernel applies the process umask (as for
    ``open(path, "w")``), so the umask is never read or changed (changing it, even for
    an instant, would race with other threads creating files).
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(_ATTEMPTS):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}{suffix}"
        try:
            fd = os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(path))


def _naming(err: OSError, path: Path, tmp: Path | None) -> OSError:
    """``err`` again, naming ``path`` where it named the temporary or nothing."""
    names = {None, str(tmp)} if tmp is not None else {None}
    if err.filename is not None and str(err.filename) not in names:
        return err  # about another file (an input read inside the block): keep it
    if err.errno is None:
        return err
    strerror = err.strerror or os.strerror(err.errno)
    try:
        return type(err)(err.errno, strerror, str(path))
    except TypeError:  # a subclass with its own signature
        return OSError(err.errno, strerror, str(path))


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` on success.

    On an exception the temporary file is removed and ``path`` is untouched. An
    :class:`OSError` of the operating system about the temporary file (or about no
    file, as a full disk during ``write()``) is raised again naming ``path``.

    Parameters
    ----------
    path : path-like
        Final file name; its folder is created if needed.
    suffix : str, optional
        Suffix of the temporary file (default: that of ``path``, so that writers
        that choose a format by suffix still work).
    """
    path = Path(path)
    tmp: Path | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = _create_temporary(path, suffix if suffix is not None else path.suffix)
    except OSError as err:  # name the file asked for, not the temporary
        raise type(err)(err.errno, err.strerror, str(path)) from None
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            named = _naming(err, path, tmp)
            if named is not err:
                raise named from None
        raise
