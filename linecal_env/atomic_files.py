"""Write files so that no reader ever sees a partial one: the one home of the temp-file and
``os.replace`` dance.

Each file is first written in full to a temp file beside it (same folder, so the final
``os.replace`` is atomic) and fsynced; only then is it renamed into place. A failure while
writing (disk full, permissions) leaves no partial file and no temp file behind.

- :func:`write_text_atomically` — one text file, into an existing folder;
- :func:`write_files_atomically` — several files, renamed into place only when every one is on
  disk; missing folders are created, and removed again if the call fails;
- :func:`write_json_document` — one JSON document (strict JSON), missing folders created.

A replaced file keeps its permissions; a new one gets those of a plain ``open()`` (0666 less
the umask), not the temp file's private 0600.
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
import threading
from pathlib import Path

_umask_lock = threading.Lock()


def write_text_atomically(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` via a temp file in the same folder and ``os.replace``.

    A failure at any point leaves no partial file (and no temp file) behind.
    """
    path = Path(path)
    tmp = _write_temp(path, text.encode())
    try:
        os.replace(tmp, path)
    except BaseException:
        _unlink(tmp)
        raise


def write_json_document(doc: object, path: str | Path) -> Path:
    """Write ``doc`` as JSON (indent 1) to ``path`` atomically, creating missing folders; the path.

    Strict JSON: NaN or infinity raises ``ValueError`` before anything is written (map them to
    ``None`` first), so no reader gets a file that standard JSON parsers reject.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomically(path, json.dumps(doc, indent=1, allow_nan=False))
    return path


def write_files_atomically(files: dict[Path, str | bytes]) -> None:
    """Write ``{path: text or bytes}``; an error before the renames leaves nothing behind."""
    created: list[Path] = []
    temps: list[tuple[str, Path]] = []
    try:
        _make_folders({Path(p).parent for p in files}, created)
        for path, content in files.items():
            path = Path(path)
            temps.append((_write_temp(path, content.encode() if isinstance(content, str) else content), path))
        for tmp, path in temps:
            os.replace(tmp, path)
    except BaseException:
        for tmp, _ in temps:
            _unlink(tmp)
        for folder in sorted(created, key=lambda p: len(p.parts), reverse=True):
            try:
                folder.rmdir()
            except OSError:
                pass
        raise


def _write_temp(path: Path, content: bytes) -> str:
    """``content`` in a new, fsynced temp file beside ``path``; its name. Nothing is left on failure."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _mode_for(path))
        with os.fdopen(fd, "wb") as fh:
            fh.write(content)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        _unlink(tmp)
        raise
    return tmp


def _unlink(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def _make_folders(folders: set[Path], created: list[Path]) -> None:
    """Create missing folders, appending each one created to ``created`` (to undo on failure)."""
    for folder in sorted(folders):
        missing = []
        p = folder
        while not p.exists():
            missing.append(p)
            if p.parent == p:
                break
            p = p.parent
        if p.exists() and not p.is_dir():
            raise NotADirectoryError(f"{p}: exists and is not a folder")
        for new in reversed(missing):
            new.mkdir()
            created.append(new)


def _mode_for(path: Path) -> int:
    """The permissions ``path`` should have: its own if it exists, else 0666 less the umask."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except FileNotFoundError:
        with _umask_lock:  # the umask can only be read by setting it
            umask = os.umask(0o022)
            os.umask(umask)
        return 0o666 & ~umask
