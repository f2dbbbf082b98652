"""Crash-safe file writing and directory locks: the one way handprior puts a file on disk.

The guarantee, for every function here that writes ``path``:

* **All or nothing.** Readers see the old content of ``path`` (or no file) until the call returns, and the
  complete new content after it; never a partial file. The content is written to a temporary file beside
  ``path`` (:func:`temporary_path`: a dot-file ending in :data:`PARTIAL_SUFFIX`), fsynced, renamed over
  ``path``, and the directory is fsynced.
* **Durable on return.** When the call returns, the file and its directory entry are on disk: a crash or power
  loss afterwards keeps it.
* **Durable on return** can be waived (``durable=False``) only for scratch files that a later durable
  :func:`move_into_place` publishes, such as a dataset writer's staged episode files.
* **A killed writer leaves only a temporary file**, which every reader ignores (a dot-file; pyarrow datasets
  and directory scans skip it) and a repairing writer may delete (its name ends in :data:`PARTIAL_SUFFIX`).

:class:`DirectoryLock` gives one process at a time a directory (a rollout store, a dataset): an exclusive
``flock`` on ``DIR/.lock``, which holds the holder's pid and host for error messages. The kernel releases the
lock when its holder exits or is killed, so a lock file left by a dead process is simply taken over; there is
never a stale lock to delete by hand. On network file systems the lock is as good as their ``flock``
(NFS emulates it with byte-range locks, which work across hosts).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import secrets
import socket
from pathlib import Path
from typing import Any, Callable, Iterator

from handprior.errors import HandpriorError

PARTIAL_SUFFIX = ".partial"
"""Every temporary file ends in this suffix until it is complete and renamed into place."""
LOCK_FILE = ".lock"
"""The lock file of a :class:`DirectoryLock`, inside the locked directory."""


def temporary_path(path: str | Path) -> Path:
    """A fresh temporary name beside ``path``: ``.NAME.PID-RANDOM.partial`` (unique across processes and hosts)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(3)}{PARTIAL_SUFFIX}")


def fsync_path(path: str | Path) -> None:
    """Flush a closed file's content, or a directory's entries (files created, renamed or deleted in it), to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def move_into_place(src: str | Path, dst: str | Path, durable: bool = True) -> None:
    """Rename the complete file ``src`` to ``dst`` (same file system); ``durable``: fsync ``src`` first and the
    directory of ``dst`` after (a crash may then leave ``src`` behind as well, never lose ``dst``)."""
    src, dst = Path(src), Path(dst)
    if durable:
        fsync_path(src)
    os.replace(src, dst)
    if durable:
        fsync_path(dst.parent)


@contextlib.contextmanager
def atomic_path(path: str | Path, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path for the caller to write ``path``'s new content to (with any library: torch,
    safetensors, pyarrow, an encoder); on leaving the block it is moved into place with the module's guarantee.
    If the block raises, the temporary file is deleted and ``path`` is untouched. Creates missing parent
    directories.

    ``durable=False`` keeps all-or-nothing but skips the fsyncs: only for scratch files that a later durable
    :func:`move_into_place` publishes (e.g. staged episode files), or that a crash may lose.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_path(path)
    try:
        yield tmp
        move_into_place(tmp, path, durable)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write(path: str | Path, write: Callable[[Any], None], durable: bool = True) -> None:
    """Write ``path`` by calling ``write`` with a binary file object open for writing (module guarantee)."""
    with atomic_path(path, durable) as tmp:
        with open(tmp, "wb") as f:
            write(f)


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` (module guarantee)."""
    atomic_write(path, lambda f: f.write(data))


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` (module guarantee)."""
    write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, value: Any, indent: int | None = 2) -> None:
    """Write ``value`` as JSON plus a final newline to ``path`` (module guarantee)."""
    write_text(path, json.dumps(value, indent=indent) + "\n")


def append_line(path: str | Path, line: str) -> None:
    """Append ``line`` (a newline is added) to ``path`` in one ``write`` and fsync it, creating the file if needed.

    Not all-or-nothing like the writes above: a crash mid-append may leave a torn last line (bytes after the
    last newline), which a reader of such a log must ignore or cut; every complete line is durable.
    """
    path = Path(path)
    created = not path.exists()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, (line + "\n").encode("utf-8"))
        os.fsync(fd)
    finally:
        os.close(fd)
    if created:
        fsync_path(path.parent)


class LockHeldError(HandpriorError, RuntimeError):
    """Another live process holds the directory's lock; the message names the directory, pid and host."""


class DirectoryLock:
    """Exclusive, non-blocking lock of one directory for one process (see the module docstring).

    ``acquire`` raises :class:`LockHeldError` at once if another live process holds it; ``release`` deletes the
    lock file. Use as a context manager or call :meth:`acquire` / :meth:`release`; acquiring twice in the same
    object is a no-op.
    """

    def __init__(self, directory: str | Path):
        self.directory = Path(directory)
        self.path = self.directory / LOCK_FILE
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """This object holds the lock."""
        return self._fd is not None

    def acquire(self) -> None:
        if self._fd is not None:
            return
        self.directory.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                holder = read_lock_holder(self.path)
                raise LockHeldError(
                    f"{self.directory} is in use by pid {holder.get('pid', '?')} on {holder.get('host', '?')} "
                    f"({self.path})"
                ) from None
            if _same_file(fd, self.path):
                break
            os.close(fd)  # the holder released (and deleted) the file between our open and flock: try again
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname()}).encode())
        os.fsync(fd)
        self._fd = fd

    def release(self) -> None:
        """Delete the lock file and drop the lock (deleting first, so no one locks a file about to vanish)."""
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> DirectoryLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def read_lock_holder(path: str | Path) -> dict:
    """The ``{"pid", "host"}`` written into a lock file; ``{}`` if missing or unreadable."""
    try:
        holder = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}
    return holder if isinstance(holder, dict) else {}


def _same_file(fd: int, path: Path) -> bool:
    try:
        on_disk = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (mine.st_dev, mine.st_ino) == (on_disk.st_dev, on_disk.st_ino)
