"""Syntax check of the viewer's browser JavaScript with Node.js (test support).

:func:`check_script` compiles a source the way a browser compiles a classic
``<script>`` element (``vm.Script``: the ECMAScript *Script* goal, so a
top-level ``return`` or ``import`` is an error, unlike ``node --check`` on a
CommonJS file) without running any of it. Node.js is Debian's ``nodejs``
package, which ``scripts/install_chromium.sh`` installs in CI.
"""

from __future__ import annotations

import shutil
import subprocess

__all__ = ["NODE_MISSING", "check_script", "node_command"]

NODE_MISSING = (
    "Node.js (`node`) is not installed: the viewer's JavaScript cannot be syntax-checked "
    "(scripts/install_chromium.sh installs Debian's nodejs)"
)

#: Exit status of the compile step for a syntax error (anything else: node itself failed).
_SYNTAX_ERROR = 3

_COMPILE = f"""
const source = require('fs').readFileSync(0, 'utf8');
try {{
  new (require('vm').Script)(source, {{ filename: process.argv[1] }});
}} catch (e) {{
  process.stderr.write(String((e && e.stack) || e) + '\\n');
  process.exit({_SYNTAX_ERROR});
}}
process.stdout.write('compiled\\n');
"""


def node_command() -> str | None:
    """The Node.js executable on PATH, or None."""
    return shutil.which("node") or shutil.which("nodejs")


def check_script(source: str, name: str = "script.js") -> str | None:
    """Compile ``source`` as a classic browser script (nothing runs).

    Args:
        source: JavaScript text.
        name: File name shown in the error message.

    Returns:
        None when it compiles, else node's error message (a ``SyntaxError``).

    Raises:
        RuntimeError: Node.js is missing or did not run the check.
    """
    node = node_command()
    if node is None:
        raise RuntimeError(NODE_MISSING)
    proc = subprocess.run(
        [node, "-e", _COMPILE, name],
        input=source,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    if proc.returncode == 0 and proc.stdout.strip() == "compiled":
        return None
    if proc.returncode == _SYNTAX_ERROR:
        return proc.stderr
    raise RuntimeError(f"{node} did not run the check (exit {proc.returncode}): {proc.stderr}")
