"""planner.files: every file written atomically, with the permissions a plain open() gives."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from planner.files import atomic_path, write_text_atomic


def test_atomic_files_follow_the_umask_and_leave_nothing_behind(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        out = write_text_atomic(tmp_path / "a" / "r.json", "{}\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert out.read_text() == "{}\n"
    with pytest.raises(KeyboardInterrupt), atomic_path(out) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert out.read_text() == "{}\n"  # the old file is whole
    assert [p.name for p in out.parent.iterdir()] == ["r.json"]  # no temporary file left
