"""Output folders that are safe to write: one writer at a time, and a folder is either a
finished run or clearly marked partial.

``claimed(out, command)`` is what every command with an ``--out`` runs inside:

- the name is checked (not empty) and the place made and proved writable before any work;
- a lock file (``LOCK_FILE`` in the folder; ``<file>.lock`` beside a single output file)
  holds the writer's process, host, command and start; a second writer is refused with a
  ``RunFolderError`` naming the holder. A lock whose process is gone (a killed run on this
  host) is taken over. Claims nest within one process (``main`` trains into its folder);
- while the command runs, the folder holds ``PARTIAL_FILE``; it goes when the command
  succeeds, so a failed or interrupted run leaves a folder marked partial, which
  ``check_finished`` (``read_config``, so ``load_policy`` and ``evaluate``) refuses.

``write_text`` and ``write_json`` write a file atomically: into a temporary sibling, renamed
over the target on success, so a reader never sees half a file. ``write_json`` writes no NaN
or infinity (JSON has none): they become ``null``.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import math
import os
import secrets
import socket
from collections.abc import Iterator
from pathlib import Path

from mckibben_env import McKibbenError

LOCK_FILE = ".mckibben.lock"
PARTIAL_FILE = "PARTIAL"

# The folders and files this process holds, with how deeply each claim is nested.
_held: dict[Path, int] = {}


class RunFolderError(McKibbenError):
    """An output folder or file that cannot be written: an empty name, no permission, or
    another run writing it."""


def check_name(out, option: str = "--out") -> Path:
    """``out`` as a path, refusing an empty name (which would mean the current folder)."""
    if out is None or not str(out).strip():
        raise RunFolderError(f"{option} = {str(out)!r} is invalid: must be a non-empty path")
    return Path(out)


def _lock_path(out: Path, single_file: bool) -> Path:
    return out.with_name(out.name + ".lock") if single_file else out / LOCK_FILE


def _holder_alive(holder: dict) -> bool:
    """Whether the lock's process may still run: a process on another host is assumed to."""
    if holder.get("host") != socket.gethostname():
        return True
    try:
        os.kill(int(holder.get("pid", -1)), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, OverflowError):
        return True
    return True


def _take_lock(lock: Path, command: str, option: str) -> None:
    holder = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "command": command,
        "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    for _ in range(2):  # a second try after removing a stale lock
        try:
            descriptor = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                found = json.loads(lock.read_text())
            except (OSError, ValueError):
                found = {}
            if _holder_alive(found):
                raise RunFolderError(
                    f"{option} {lock.parent if lock.name == LOCK_FILE else lock.with_suffix('')} is being written by "
                    f"another run (mckibben {found.get('command', '?')}, process {found.get('pid', '?')} on "
                    f"{found.get('host', '?')}, since {found.get('started', '?')}); wait for it to end, or choose "
                    f"another {option} (a lock left by a run that is gone: delete {lock})"
                ) from None
            lock.unlink(missing_ok=True)
            continue
        except OSError as error:
            raise RunFolderError(f"{option} {lock.parent}: cannot write there ({error.strerror})") from None
        with os.fdopen(descriptor, "w") as file:
            json.dump(holder, file)
        return
    raise RunFolderError(f"{option} {lock}: another run took the lock at the same moment; try again")


@contextlib.contextmanager
def claimed(out, command: str, *, single_file: bool = False, option: str = "--out") -> Iterator[Path]:
    """Holds ``out`` (a folder, or with ``single_file`` one output file) for ``command`` while
    the block runs (module docs): checked and made before any work, locked, marked partial
    until the block succeeds."""
    out = check_name(out, option)
    key = out.absolute()
    if key in _held:  # nested in this process's own claim
        _held[key] += 1
        try:
            yield out
        finally:
            _held[key] -= 1
        return
    folder = out.parent if single_file else out
    if single_file and out.is_dir():
        raise RunFolderError(f"{option} {out}: is a folder; a file path is expected")
    if not single_file and out.exists() and not out.is_dir():
        raise RunFolderError(f"{option} {out}: is a file; a folder is expected")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise RunFolderError(f"{option} {out}: cannot make the folder ({error.strerror})") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise RunFolderError(f"{option} {out}: cannot write there (permission denied)")
    lock = _lock_path(out, single_file)
    _take_lock(lock, command, option)
    _held[key] = 1
    partial = None if single_file else out / PARTIAL_FILE
    before = None if partial is None or partial.exists() else _snapshot(out)
    try:
        if partial is not None:
            partial.write_text(
                f"mckibben {command} is writing this folder, or was and did not finish (process {os.getpid()} on "
                f"{socket.gethostname()}): its files may be incomplete or mixed with an earlier run's\n"
            )
        yield out
        if partial is not None:
            partial.unlink(missing_ok=True)
    except BaseException:
        # A command that failed before writing anything (bad input) leaves the folder as it was.
        if partial is not None and before is not None and _snapshot(out) == before:
            partial.unlink(missing_ok=True)
        raise
    finally:
        del _held[key]
        lock.unlink(missing_ok=True)


def claimed_if(out, command: str, **options):
    """``claimed(out, command, **options)`` when ``out`` is given (a command with an
    ``--out``), else a block that holds nothing."""
    return contextlib.nullcontext() if out is None else claimed(out, command, **options)


def _snapshot(folder: Path) -> dict:
    """Every file under ``folder`` but the lock and the marker, with its size and time."""
    found = {}
    for path in folder.rglob("*"):
        if path.name in (LOCK_FILE, PARTIAL_FILE) or not path.is_file():
            continue
        status = path.stat()
        found[path.relative_to(folder)] = (status.st_size, status.st_mtime_ns)
    return found


def check_finished(folder, what: str = "run folder") -> None:
    """Refuses a folder marked partial (a run that failed, was interrupted, or still runs),
    unless this process is the one writing it."""
    folder = Path(folder)
    if (folder / PARTIAL_FILE).exists() and folder.absolute() not in _held:
        raise RunFolderError(
            f"{folder} is a partial {what}: the run that wrote it failed, was interrupted or is still running "
            f"({(folder / PARTIAL_FILE).read_text().strip()}); run it again"
        )


def write_text(path, text: str) -> None:
    """Writes ``text`` to ``path`` atomically: into a temporary sibling, then renamed."""
    path = Path(path)
    # Created as a plain open() creates a file (mode 0666 less the process's umask, applied by
    # the kernel), not as mkstemp does (0600); O_EXCL with a random name keeps it our own file.
    for _ in range(100):
        temporary = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:
            continue
    else:
        raise FileExistsError(f"no free temporary name beside {path}")
    try:
        with os.fdopen(descriptor, "w") as file:
            file.write(text)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def json_ready(value):
    """``value`` with every non-finite float (NaN, infinity) replaced by None, at any depth."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    return value


def json_text(document) -> str:
    """``document`` as the project writes JSON (indent 2, a final newline), NaN-free."""
    return json.dumps(json_ready(document), indent=2, allow_nan=False) + "\n"


def write_json(path, document) -> None:
    """Writes ``document`` to ``path`` as JSON, atomically and NaN-free."""
    write_text(path, json_text(document))
