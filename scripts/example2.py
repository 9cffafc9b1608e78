#!/usr/bin/env python3
"""The paper's Example 2 from Python: three Table I arms and two blocks.

Usage: python scripts/example2.py [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from example1 import run


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    return run("example2", args.out)


if __name__ == "__main__":
    raise SystemExit(main())
