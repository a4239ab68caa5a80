"""The writer lock of an output directory: one writer at a time, whoever writes it.

Every command that writes a folder of results (``reproduce``, ``run``, ``compare``, ``optimize``,
``atlas``, ``slew``, ``codegen``, ``report``; and :func:`~qpsteer.campaign.run_campaign`,
:func:`~qpsteer.campaign.run_single` as library calls) holds ``OUT/qpsteer.lock`` while it
writes; a sweep holds ``OUT/sweep.lock`` (:func:`qpsteer.sweep.table.writer_lock`). A second
writer started into ``OUT`` meanwhile is refused before it writes anything, with a named error
(:class:`~qpsteer.errors.OutputLockedError`; :class:`~qpsteer.errors.SweepLockedError` for a
sweep) that names the process holding the lock. Two writers into one folder would otherwise
interleave their files: a summary of one run's table beside another run's figures.

The lock is a POSIX record lock on the file: held by the process that took it (not by the worker
processes it forks), released by the system when that process ends, however it ends (also on
SIGKILL), so a killed run never leaves a stale lock. A command removes its ``qpsteer.lock`` when it
ends, so that a results folder (or a folder of flight C) holds only results; a run killed with
SIGKILL leaves the file, unlocked, and the next writer takes it. A sweep's ``sweep.lock`` stays.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from qpsteer._validate import as_path
from qpsteer.errors import OutputLockedError

__all__ = ["OUT_LOCK", "writer_lock"]

#: The lock file of a command's output directory (a sweep's is ``sweep.lock``).
OUT_LOCK = "qpsteer.lock"

#: How often :func:`writer_lock` opens its file again when the writer before it removed it meanwhile.
MAX_ATTEMPTS = 100

#: (directory, lock name) -> (thread, depth) of the writers of this process.
_HELD: dict[tuple[str, str], tuple[int, int]] = {}
_HELD_LOCK = threading.Lock()


def _try_lock(fd: int) -> bool:
    """Take the exclusive lock of the open file ``fd`` without waiting; False if another holds it."""
    if sys.platform == "win32":  # pragma: no cover - not tested on Windows
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True
    import fcntl

    try:
        # A POSIX record lock: held by this process only (not by a process pool's forked
        # workers), released by the system when the process ends (also on SIGKILL).
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


def _lock_file(path: Path, what: str, error: type[OutputLockedError]) -> int:
    """The open, locked lock file ``path`` (a descriptor), or ``error`` if another process holds it.

    A writer that lets go removes its file while it still holds the lock; a writer that had opened
    that file before then gets the lock of a file no longer at ``path``, and so opens it again.
    """
    for _ in range(MAX_ATTEMPTS):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        if not _try_lock(fd):
            pid, _, holder = os.read(fd, 200).decode(errors="replace").strip().partition(" ")
            os.close(fd)
            raise error(
                f"{path.parent} is being written by another {holder or what} (process {pid or '?'}): "
                f"wait for it to end, or use another --out"
            )
        try:
            if os.path.samestat(os.fstat(fd), os.stat(path)):
                return fd
        except OSError:  # removed meanwhile: open it again
            pass
        os.close(fd)
    raise error(f"{path.parent}: its lock file {path.name} keeps being replaced; is another writer running?")


@contextmanager
def writer_lock(
    out: str | Path,
    *,
    name: str = OUT_LOCK,
    what: str = "command",
    error: type[OutputLockedError] = OutputLockedError,
    reentrant: bool = True,
    remove: bool = True,
) -> Iterator[Path]:
    """Hold the writer lock ``out/name`` of the output directory ``out`` (created if needed).

    Args:
        out: The output directory.
        name: The lock file's name in it.
        what: What writes (``"sweep"``, ``"command"``): written into the lock file with the
            process id, for the message of a writer refused meanwhile.
        error: The exception raised when another writer holds the lock.
        reentrant: Whether the thread that holds the lock may take it again (a command that
            calls :func:`~qpsteer.campaign.run_campaign`); a sweep's is not.
        remove: Remove the lock file when the block ends (a sweep's ``sweep.lock`` stays).

    Yields:
        ``out`` as a Path.

    Raises:
        OutputLockedError: (or ``error``) Another process, or another thread of this process,
            holds it (this thread too unless ``reentrant``); the message names the process.
            Nothing was written.
        InputTypeError, ParameterError: ``out`` is no path (:func:`~qpsteer._validate.as_path`).
    """
    root = as_path(out, "out")
    root.mkdir(parents=True, exist_ok=True)
    key = (str(root.resolve()), name)
    me = threading.get_ident()
    with _HELD_LOCK:  # a record lock is per process: this process's own writers are kept here
        holder = _HELD.get(key)
        if holder is None:
            _HELD[key] = (me, 1)
        elif holder[0] == me and reentrant:  # one call deeper: a command calling run_campaign
            _HELD[key] = (me, holder[1] + 1)
    if holder is not None and (holder[0] != me or not reentrant):
        raise error(f"{root} is being written by another {what} of this process: use another out")
    if holder is not None:
        try:
            yield root
        finally:
            with _HELD_LOCK:
                _HELD[key] = (me, _HELD[key][1] - 1)
        return
    try:
        path = root / name
        fd = _lock_file(path, what, error)
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {what}\n".encode())  # for the message of a refused writer
            yield root
        finally:
            if remove:  # still holding the lock: a writer that opened this file sees it gone
                with suppress(OSError):
                    path.unlink()
            os.close(fd)  # releases the lock
    finally:
        with _HELD_LOCK:
            _HELD.pop(key, None)
