"""The per-variant files of a sweep: ``DIR/variants/``, written as variants finish.

For each finished variant, ``variants/ID.result.json.gz`` (its result
document, when planning got that far) is written first, then
``variants/ID.json``, the record: the variant's id, varied values and table
row, and the name and SHA-256 of its result file. Both are written
atomically (:mod:`planner.files`), so an interrupt leaves either a complete
file or none. A record is *done* when it parses, carries this format, its id
and values are the variant's, and its result file is present with that
SHA-256; a rerun of the sweep skips done variants and plans the rest.
"""

from __future__ import annotations

import gzip
import hashlib
import json
from pathlib import Path
from typing import Any

from planner.files import write_bytes_atomic, write_json_atomic
from planner.sweeps.variant import Variant

__all__ = ["RECORD_FORMAT", "VariantStore"]

#: The ``format`` of a variant record.
RECORD_FORMAT = "ssvplan.sweep-variant/1"


class VariantStore:
    """Reads and writes the variant files under ``root / "variants"``.

    Args:
        root: The sweep's output folder.
    """

    def __init__(self, root: Path) -> None:
        """Use ``root / "variants"``."""
        self.folder = Path(root) / "variants"

    def record_path(self, variant_id: str) -> Path:
        """The record file of a variant."""
        return self.folder / f"{variant_id}.json"

    def result_path(self, variant_id: str) -> Path:
        """The (gzip-compressed) result document of a variant."""
        return self.folder / f"{variant_id}.result.json.gz"

    def write(self, variant: Variant, row: dict[str, Any], result_gz: bytes | None) -> Path:
        """Store a finished variant: the result first, then the record that marks it done.

        Returns:
            The record's path.
        """
        result = None
        if result_gz is not None:
            write_bytes_atomic(self.result_path(variant.id), result_gz)
            result = {"file": self.result_path(variant.id).name,
                      "sha256": hashlib.sha256(result_gz).hexdigest()}
        record = {"format": RECORD_FORMAT, "id": variant.id, "values": variant.values,
                  "row": row, "result": result}
        return write_json_atomic(self.record_path(variant.id), record)

    def load(self, variant: Variant) -> dict[str, Any] | None:
        """The variant's record when it is done (see the module docstring), else None."""
        try:
            record = json.loads(self.record_path(variant.id).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(record, dict) or record.get("format") != RECORD_FORMAT:
            return None
        if record.get("id") != variant.id or not isinstance(record.get("row"), dict):
            return None
        if json.dumps(record.get("values"), sort_keys=True) != json.dumps(variant.values,
                                                                          sort_keys=True):
            return None
        result = record.get("result")
        if result is not None:
            try:
                data = self.result_path(variant.id).read_bytes()
            except OSError:
                return None
            if not isinstance(result, dict) or \
                    hashlib.sha256(data).hexdigest() != result.get("sha256"):
                return None
        return record

    def read_result(self, variant_id: str) -> dict[str, Any]:
        """A variant's result document."""
        return json.loads(gzip.decompress(self.result_path(variant_id).read_bytes()))
