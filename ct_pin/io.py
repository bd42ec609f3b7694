"""File I/O shared by every module.

- Reading: :func:`read_yaml`, :func:`parse_yaml` and :func:`read_json`, whose errors name the
  file (and the line); a corrupt or absurdly nested file is an error, never a traceback.
- Atomic writes (:func:`write_json`, :func:`write_text`, :func:`write_yaml`, :func:`write_npz`,
  :func:`atomic_file`): a temporary file beside the target, then a rename, so a crash, Ctrl-C or
  a full disk never leaves a half-written file. New files get the mode the umask gives. Any
  ``OSError`` becomes an :class:`~ct_pin.errors.OutputError` naming the file.
- :class:`RunDirectory`: an output directory written as one transaction (built aside in a
  hidden sibling, locked against a second writer, marked ``INCOMPLETE`` until it is complete,
  moved into place at the end; ``docs/reliability.md`` states the rules).
- :func:`deferred_signals`: SIGINT / SIGTERM wait until a block of writes is done.
- :func:`available_memory` and :func:`free_disk`: what a run may use (``ct_pin.sim.run``
  refuses a run whose log cannot fit).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import json
import os
import secrets
import shutil
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import IO, Any

import numpy as np
import yaml

from ct_pin.errors import ConfigError, CtPinError, OutputError


# ---------------------------------------------------------------------------- reading
def parse_yaml(text: str, source: str | None, error: type[ConfigError] = ConfigError) -> Any:
    """Parse YAML text; any problem is an ``error`` naming ``source`` (and the line).

    Args:
        text: the YAML text.
        source: the file (or ``--set FIELD``) it came from, for messages.
        error: the :class:`ConfigError` subclass to raise.

    Returns:
        The parsed document (None for empty text).
    """
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise error(f"{line}YAML syntax error: {problem}", source) from None
    except RecursionError:  # PyYAML's parser recurses once per nesting level
        raise error("YAML nested too deeply to read (hundreds of levels)", source) from None


def read_yaml(path: str | Path, error: type[ConfigError] = ConfigError) -> Any:
    """Parse a YAML file; any problem is an ``error`` naming the file (and the line).

    Args:
        path: the file.
        error: the :class:`ConfigError` subclass to raise.

    Returns:
        The parsed document (None for an empty file).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error("file not found", str(p)) from None
    except UnicodeDecodeError:
        raise error("cannot read: not UTF-8 text", str(p)) from None
    except OSError as exc:
        raise error(f"cannot read: {exc.strerror or exc}", str(p)) from None
    return parse_yaml(text, str(p), error)


def read_json(path: str | Path) -> Any:
    """Parse a JSON file; a missing, unreadable or corrupt file is a CtPinError naming it."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CtPinError(f"{p}: file not found") from None
    except UnicodeDecodeError:
        raise CtPinError(f"{p}: corrupt (not UTF-8 text)") from None
    except OSError as exc:
        raise CtPinError(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        return json.loads(text)
    except RecursionError:
        raise CtPinError(f"{p}: corrupt (JSON nested too deeply)") from None
    except ValueError as exc:
        raise CtPinError(f"{p}: corrupt (not valid JSON: {exc})") from None


# ---------------------------------------------------------------------------- writing
def output_error(exc: OSError, path: str | Path, action: str = "cannot write") -> OutputError:
    """An :class:`OutputError` naming ``path`` for an ``OSError`` (one line, no traceback)."""
    reason = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        reason += " (the disk, a quota or a file size limit is full)"
    return OutputError(f"{path}: {action}: {reason}", str(path))


def make_dirs(path: str | Path) -> Path:
    """``mkdir -p``; an ``OSError`` (a file in the way, no permission) is an OutputError."""
    p = Path(path)
    if os.path.isdir(p):
        return p
    for q in [p, *p.parents]:  # name the file that is in the way
        if os.path.lexists(q) and not os.path.isdir(q):
            raise OutputError(f"{p}: cannot create the directory: {q} is a file", str(p))
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(exc, p, "cannot create the directory") from None
    return p


def _fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (best effort: not every filesystem allows it)."""
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _new_temp(directory: Path, name: str) -> tuple[int, Path]:
    """A new, exclusive temporary file in ``directory``, mode 0666 minus the umask."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    while True:
        tmp = directory / f".{name}.{secrets.token_hex(4)}.tmp"
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:  # pragma: no cover - 32 random bits
            continue


def _atomic(path: Path, write: Callable[[IO[Any]], Any], mode: str = "w") -> None:
    """Write ``path`` through a temporary file and a rename; OSError -> OutputError."""
    make_dirs(path.parent)
    if os.path.isdir(path):
        raise OutputError(f"{path}: cannot write: it is a directory", str(path))
    try:
        fd, tmp = _new_temp(path.parent, path.name)
    except OSError as exc:
        raise output_error(exc, path) from None
    try:
        encoding = None if "b" in mode else "utf-8"
        with os.fdopen(fd, mode, encoding=encoding) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise output_error(exc, path) from None
        raise
    _fsync_dir(path.parent)


def atomic_file(path: str | Path, write: Callable[[IO[Any]], Any], binary: bool = True) -> None:
    """Write a file atomically with ``write(fh)`` (plots: ``fig.savefig(fh, format="png")``)."""
    _atomic(Path(path), write, "wb" if binary else "w")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.floating | float):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_json(path: str | Path, data: Any) -> None:
    """Write JSON atomically (non-finite floats become null)."""
    _atomic(Path(path), lambda fh: json.dump(_jsonable(data), fh, indent=2, sort_keys=False))


def write_text(path: str | Path, text: str) -> None:
    """Write a text file atomically."""
    _atomic(Path(path), lambda fh: fh.write(text))


def write_yaml(path: str | Path, data: Any) -> None:
    """Write YAML atomically."""
    _atomic(Path(path), lambda fh: yaml.safe_dump(_jsonable(data), fh, sort_keys=False))


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Write a compressed .npz atomically."""
    _atomic(Path(path), lambda fh: np.savez_compressed(fh, **arrays), mode="wb")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- locks
class FileLock:
    """An exclusive, non-blocking lock on ``path`` (``flock``; released when the process dies).

    The lock file is removed on release; the inode check after locking makes that safe
    against a process that opened the file just before it was removed.

    Args:
        path: the lock file.
        busy: the message of the :class:`OutputError` raised when another process holds it.
    """

    def __init__(self, path: str | Path, busy: str) -> None:
        self.path = Path(path)
        self.busy = busy
        self._fd: int | None = None

    def acquire(self) -> FileLock:
        """Take the lock.

        Raises:
            OutputError: another process holds it, or the lock file cannot be created.
        """
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return self
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise output_error(exc, self.path) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise OutputError(self.busy, str(self.path)) from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                return self
            os.close(fd)  # removed by its previous holder meanwhile: lock the new file

    def release(self) -> None:
        """Remove the lock file and unlock."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FileLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


# ---------------------------------------------------------------------------- run directories
MARKER = "INCOMPLETE"
"""A directory holding this file is not a complete run (the file says why)."""
STAMP = ".ct-pin"
"""An empty file in every directory :class:`RunDirectory` writes (``--force`` may replace it)."""


def is_staging(name: str) -> bool:
    """Whether a directory name is a :class:`RunDirectory` being built (``.NAME.part-...``)."""
    return name.startswith(".") and ".part-" in name


def _renameat2_exchange() -> Callable[[Path, Path], bool] | None:
    """Linux's atomic ``renameat2(RENAME_EXCHANGE)``, or None where it is unavailable."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    at_fdcwd, rename_exchange = -100, 2

    def exchange(a: Path, b: Path) -> bool:
        r = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
        if r == 0:
            return True
        err = ctypes.get_errno()
        if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):  # not on this filesystem
            return False
        raise OSError(err, os.strerror(err), str(b))

    return exchange


_EXCHANGE = _renameat2_exchange()


class RunDirectory:
    """An output directory written as one transaction.

    ``open()`` checks the target, takes a lock on it (``.NAME.lock`` beside it) and creates
    the hidden sibling ``.NAME.part-<pid>-<random>/`` holding :data:`STAMP` and an
    :data:`MARKER` file; the caller writes into :attr:`work`. ``commit()`` removes the marker
    (or keeps it, saying what is missing), then moves the directory into place (replacing an
    old one in one atomic exchange on Linux) and unlocks. So a run directory is either complete,
    marked ``INCOMPLETE``, or still hidden under its ``.part-`` name; killed at any point, the
    old directory is never mixed with new files.

    Args:
        target: the directory to write.
        replace: replace an existing non-empty ``target`` (``--force``); otherwise refuse it.
        unique: a default path: if ``target`` exists or is locked, use ``target-2``, ``-3``...
        kind: what it is, for messages (``run directory``, ``comparison``).
    """

    def __init__(
        self,
        target: str | Path,
        *,
        replace: bool = False,
        unique: bool = False,
        kind: str = "run directory",
    ) -> None:
        self.target = Path(target)
        self.replace = replace
        self.unique = unique
        self.kind = kind
        self.path = self.target
        self.work = self.target
        self._lock: FileLock | None = None
        self._open = False

    # ------------------------------------------------------------------ opening
    def _check(self, target: Path) -> None:
        if target.is_symlink():
            raise OutputError(
                f"{target}: is a symbolic link; give the directory it points to", str(target)
            )
        if not os.path.lexists(target):
            return
        if not os.path.isdir(target):
            raise OutputError(f"{target}: exists and is not a directory", str(target))
        try:
            entries = [e.name for e in os.scandir(target)]
        except OSError as exc:
            raise output_error(exc, target, "cannot read") from None
        if not entries:
            return
        if not self.replace:
            raise OutputError(
                f"{target}: exists and is not empty; pass --force to replace it (the old "
                f"contents are removed once the new {self.kind} is complete) or choose another "
                "--out",
                str(target),
            )
        legacy = {"summary.json", "config.yaml"} <= set(entries) or "comparison.json" in entries
        if STAMP not in entries and MARKER not in entries and not legacy:
            raise OutputError(
                f"{target}: --force replaces only a directory ct-pin wrote, and this one holds "
                f"other files ({', '.join(sorted(entries)[:3])}, ...); remove it yourself or "
                "choose another --out",
                str(target),
            )

    def _lock_for(self, target: Path) -> FileLock:
        return FileLock(
            target.parent / f".{target.name}.lock",
            f"{target}: another ct-pin process is writing this {self.kind}; wait for it or "
            "choose another --out",
        )

    def open(self) -> Path:
        """Check and lock the target, create the hidden work directory; return it.

        Raises:
            OutputError: the target is a file, lies under a file, is not writable, is in use,
                or is a non-empty directory without ``replace``.
        """
        parent = make_dirs(self.target.parent)
        k = 1
        while True:
            target = self.target if k == 1 else Path(f"{self.target}-{k}")
            k += 1
            if self.unique and os.path.lexists(target):
                continue
            lock = self._lock_for(target)
            try:
                lock.acquire()
            except OutputError:
                if self.unique and os.path.lexists(lock.path):
                    continue
                raise
            try:
                if self.unique and os.path.lexists(target):
                    lock.release()
                    continue
                self._check(target)
            except BaseException:
                lock.release()
                raise
            break
        self._lock, self.path = lock, target
        try:
            self._remove_stale(parent, target.name)
            work = parent / f".{target.name}.part-{os.getpid()}-{secrets.token_hex(3)}"
            try:
                os.mkdir(work, 0o777)
            except OSError as exc:
                raise output_error(exc, work, "cannot create the directory") from None
            self.work = work
            self._open = True
            for name in (STAMP, MARKER):
                try:
                    (work / name).touch()
                except OSError as exc:
                    raise output_error(exc, work / name) from None
            self.note("being written (or its writer was killed)")
        except BaseException:
            self.discard()
            raise
        return self.work

    @staticmethod
    def _remove_stale(parent: Path, name: str) -> None:
        """Work directories of ``name`` left by killed writers (we hold its lock)."""
        prefix = f".{name}.part-"
        with contextlib.suppress(OSError):
            for entry in os.scandir(parent):
                if entry.name.startswith(prefix) and entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path, ignore_errors=True)

    # ------------------------------------------------------------------ writing
    def note(self, why: str) -> None:
        """Say in the marker why the directory is incomplete (best effort: the disk may be full)."""
        with contextlib.suppress(OSError):
            (self.work / MARKER).write_text(
                f"ct-pin: this {self.kind} is incomplete: {why}\n", encoding="utf-8"
            )

    def commit(self, complete: bool = True, why: str = "") -> Path:
        """Move the work directory into place (complete, or marked :data:`MARKER` with ``why``).

        Returns:
            The directory's final path.

        Raises:
            OutputError: it cannot be moved (then it stays in :attr:`work`, named in the
                message).
        """
        if not self._open:
            raise RuntimeError("RunDirectory.commit() without open()")
        work, target = self.work, self.path
        if complete:
            with contextlib.suppress(FileNotFoundError):
                (work / MARKER).unlink()
        else:
            self.note(why)
        _fsync_dir(work)
        try:
            if os.path.isdir(target) and not os.path.islink(target):
                if not self.replace and os.listdir(target):
                    raise OSError(errno.ENOTEMPTY, "a non-empty directory appeared there")
                self._swap(work, target)
            else:
                os.rename(work, target)
        except OSError as exc:
            self._open = False
            self.release()
            raise OutputError(
                f"{target}: cannot move the {self.kind} into place ({exc.strerror or exc}); "
                f"it is in {work}",
                str(target),
            ) from None
        _fsync_dir(target.parent)
        self._open = False
        self.work = target
        self.release()
        return target

    @staticmethod
    def _swap(work: Path, target: Path) -> None:
        """Replace the directory ``target`` by ``work``; the old one is removed afterwards."""
        if _EXCHANGE is not None and _EXCHANGE(work, target):
            shutil.rmtree(work, ignore_errors=True)  # the old directory, now under work's name
            return
        # No atomic exchange here: the old directory goes aside first (killed between the two
        # renames, it is still there, under .NAME.part-old-...).
        old = target.parent / f".{target.name}.part-old-{secrets.token_hex(3)}"
        os.rename(target, old)
        try:
            os.rename(work, target)
        except OSError:
            os.rename(old, target)
            raise
        shutil.rmtree(old, ignore_errors=True)

    def discard(self) -> None:
        """Remove the work directory (nothing worth keeping was written) and unlock."""
        if self._open:
            shutil.rmtree(self.work, ignore_errors=True)
            self._open = False
        self.release()

    def release(self) -> None:
        """Unlock (the work directory, if not committed, stays as it is)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self) -> RunDirectory:
        self.open()
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        if self._open:
            self.discard()
        self.release()


def run_dir_state(path: str | Path) -> str:
    """How a run directory looks to a reader: ``complete``, ``incomplete`` or ``absent``.

    Incomplete: it holds the :data:`MARKER`, is a hidden work directory, or lacks one of
    ``config.yaml``, ``summary.json`` and ``log.npz``.
    """
    p = Path(path)
    if not p.is_dir():
        return "absent"
    if is_staging(p.name) or (p / MARKER).exists():
        return "incomplete"
    if all((p / f).is_file() for f in ("config.yaml", "summary.json", "log.npz")):
        return "complete"
    return "incomplete"


# ---------------------------------------------------------------------------- signals
@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """SIGINT and SIGTERM received inside the block take effect when it ends.

    For the few writes that make a run directory complete. A second Ctrl-C inside the block
    interrupts at once. Outside the main thread (where handlers cannot be set) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def handler(signum: int, frame: FrameType | None) -> None:
        if signum == signal.SIGINT and signal.SIGINT in pending:
            raise KeyboardInterrupt
        pending.append(signum)

    sigs = [signal.SIGINT, *([signal.SIGTERM] if hasattr(signal, "SIGTERM") else [])]
    old = {s: signal.signal(s, handler) for s in sigs}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if pending:
            first = pending[0]
            h = old[signal.Signals(first)]
            if callable(h):
                h(first, None)
            elif h == signal.SIG_DFL:
                if first == signal.SIGINT:
                    raise KeyboardInterrupt
                os.kill(os.getpid(), first)


# ---------------------------------------------------------------------------- resources
def _read_int(path: str) -> int | None:
    try:
        text = Path(path).read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def available_cores() -> int:
    """The CPU cores this process may use (its affinity where the OS tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def available_memory() -> int | None:
    """Bytes this process may still allocate (MemAvailable, cgroup and rlimits), or None."""
    limits: list[int] = []
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                limits.append(int(line.split()[1]) * 1024)
    cg_max = _read_int("/sys/fs/cgroup/memory.max")
    cg_now = _read_int("/sys/fs/cgroup/memory.current")
    if cg_max is not None and cg_now is not None:
        limits.append(max(0, cg_max - cg_now))
    with contextlib.suppress(ImportError, OSError, ValueError):
        import resource

        for lim in (resource.RLIMIT_AS, getattr(resource, "RLIMIT_DATA", None)):
            if lim is not None:
                soft = resource.getrlimit(lim)[0]
                if soft != resource.RLIM_INFINITY:
                    limits.append(soft)
    return min(limits) if limits else None


def free_disk(path: str | Path) -> int | None:
    """Free bytes on the filesystem that holds ``path`` (or its nearest existing parent)."""
    p = Path(path).absolute()
    for q in [p, *p.parents]:
        if q.exists():
            try:
                return shutil.disk_usage(q).free
            except OSError:
                return None
    return None
