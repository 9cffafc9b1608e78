"""Files written atomically: a crash or an interrupt never leaves half of one.

Every file ssvplan writes (results, Table II, Cspace cache entries, figures,
the HTML view) goes through :func:`atomic_path`: the content is written to a
temporary file in the same folder, flushed to disk, then renamed over the
final name, so a reader sees either the old file or the new one, complete.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "write_bytes_atomic", "write_json_atomic", "write_text_atomic"]


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A temporary path to write to; renamed to ``path`` when the block succeeds.

    The temporary file lies in ``path``'s folder (created if missing), is
    named ``.NAME.*.tmp`` and keeps ``path``'s suffix as its last one (so
    writers that pick a format by suffix, such as matplotlib, still work). It
    is removed when the block raises, an interrupt included.

    Args:
        path: The final file.

    Yields:
        The temporary file's path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                               dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a plain open() would follow the umask
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: Path | str, data: bytes) -> Path:
    """Write bytes atomically (see :func:`atomic_path`); returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text_atomic(path: Path | str, text: str) -> Path:
    """Write UTF-8 text atomically (see :func:`atomic_path`); returns ``path``."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: Path | str, data: object) -> Path:
    """Write JSON (indent 1, trailing newline) atomically; returns ``path``."""
    return write_text_atomic(path, json.dumps(data, indent=1) + "\n")
