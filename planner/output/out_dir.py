"""The output folder of a run: checked before planning, never mixing two runs.

``ssvplan run --out DIR`` writes its files through an :class:`OutDir`:

* :func:`check_out_dir` runs before any planning, so a folder that cannot be
  written (or a path naming a file) is a one-line input error, not a
  traceback after minutes of planning;
* the folder holds a manifest, ``.ssvplan-manifest.json``, listing every file
  ssvplan wrote there. Before a run writes anything, the manifest is extended
  by the files it is about to write, so at every moment it covers each file
  ssvplan left (an interrupted run included). When the run ends, the files an
  earlier run wrote that this run did not are removed, and the manifest lists
  exactly this run's files. Files ssvplan did not write are never touched.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from planner.errors import PlannerError
from planner.files import write_json_atomic

__all__ = ["MANIFEST", "OutDir", "check_out_dir"]

#: The manifest's file name inside the output folder.
MANIFEST = ".ssvplan-manifest.json"
_FORMAT = "ssvplan.manifest/1"


def check_out_dir(path: Path | str, option: str = "--out") -> Path:
    """Check that ``path`` is, or can become, a folder this process can write.

    Nothing is created: the nearest existing folder is probed with a
    temporary file that is removed at once.

    Args:
        path: The output folder.
        option: How the user gave it (for the message).

    Returns:
        The folder, absolute.

    Raises:
        PlannerError: It names a file, lies under a file, or cannot be written.
    """
    out = Path(path).expanduser().absolute()
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        where = "is a file" if probe == out else f"lies under {probe}, which is a file"
        raise PlannerError(f"{option} {path}: {where}; give a folder")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise PlannerError(
            f"{option} {path}: cannot write into {probe} ({exc.strerror or exc})"
        ) from exc
    return out


class OutDir:
    """Files written into one output folder by one run, with the manifest kept true.

    Args:
        root: The folder (checked with :func:`check_out_dir` first).
    """

    def __init__(self, root: Path) -> None:
        """Read what an earlier run of ssvplan left here."""
        self.root = Path(root)
        self.earlier = _read_manifest(self.root)
        self.written: list[Path] = []
        self._announced: set[str] = set(self.earlier)

    def path(self, relative: str) -> Path:
        """Announce a file this run is about to write; returns its path.

        The manifest lists it before the file exists, so an interrupt between
        the two never leaves a file the next run cannot clean up.
        """
        rel = Path(relative).as_posix()
        if rel not in self._announced:
            self._announced.add(rel)
            self._write_manifest(sorted(self._announced))
        return self.root / rel

    def wrote(self, path: Path) -> Path:
        """Record a file as complete (written atomically)."""
        self.written.append(Path(path))
        return Path(path)

    def finish(self) -> list[Path]:
        """Remove what earlier runs wrote and this one did not; the manifest lists this run.

        Returns:
            The files removed.
        """
        mine = {p.relative_to(self.root).as_posix() for p in self.written}
        removed = []
        for rel in sorted(self._announced - mine):
            target = self.root / rel
            if target.is_file() or target.is_symlink():
                target.unlink()
                removed.append(target)
            parent = target.parent
            while parent != self.root and parent.is_dir() and not any(parent.iterdir()):
                parent.rmdir()  # a folder only ssvplan's files were in
                parent = parent.parent
        self._announced = mine
        self._write_manifest(sorted(mine))
        return removed

    def _write_manifest(self, files: list[str]) -> None:
        write_json_atomic(self.root / MANIFEST, {"format": _FORMAT, "files": files})


def _read_manifest(root: Path) -> set[str]:
    """The files an earlier run listed; unreadable or foreign manifests list nothing."""
    try:
        doc = json.loads((root / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return set()
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
        return set()
    files = doc.get("files")
    if not isinstance(files, list):
        return set()
    out = set()
    for rel in files:
        # only plain relative paths inside the folder: a manifest never reaches outside it
        if isinstance(rel, str) and rel and not os.path.isabs(rel) and ".." not in Path(rel).parts:
            out.add(Path(rel).as_posix())
    return out
