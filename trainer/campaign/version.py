"""The code version of a run: what decides its course, so that a campaign never mixes runs of two versions.

A run is chaotic in small changes (docs/results/README.md: a run re-made after R_H's fit changed is a new sample,
not a replay), so the version is a digest of the sources a run executes and of the two pinned libraries whose
floating point it follows, not a git commit: it is the same on every host that has the same code, with or without
a git checkout, and an edit to the README or to the report changes nothing. Python sources are digested as their
syntax tree without docstrings, so that comments, docstrings and formatting, which change no run, leave the version
alone and a campaign keeps its runs across such edits.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

TRAINER = Path(__file__).resolve().parents[1]
RUN_PACKAGES = ("annotators", "features", "loop", "preference", "rl", "sim")
"""The parts of ``trainer`` a run executes (the platform, the store, rendering and this package do not)."""
READ_ONLY = ("loop/report.py", "loop/landscape.py", "loop/runs.py")
"""Modules of those packages that only read finished runs."""
LIBRARIES = ("torch", "mujoco")
"""Pinned in pyproject.toml because a run's course follows their floating point."""


def _executed(path: Path) -> bytes:
    """What of a file a run executes: a Python module's syntax tree less its string statements (docstrings, and
    the attribute docstrings under fields and constants), any other file whole."""
    if path.suffix != ".py":
        return path.read_bytes()
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        for name in ("body", "orelse", "finalbody"):
            body = getattr(node, name, None)
            if isinstance(body, list) and body and isinstance(body[0], ast.stmt):
                kept = [s for s in body if not _is_string(s)]
                setattr(node, name, kept or [ast.Pass()])
    return ast.dump(tree, annotate_fields=False).encode()


def _is_string(statement: ast.stmt) -> bool:
    return (
        isinstance(statement, ast.Expr)
        and isinstance(statement.value, ast.Constant)
        and isinstance(statement.value.value, str)
    )


@functools.cache
def code_version() -> str:
    """12 hex digits of the SHA-256 of the run's sources (path and bytes, in order) and the libraries' versions.

    Once per process: a process runs the code it imported when it started, whatever changes on disk later, so a
    pool's or Ray's new worker that would import other code is refused by the version it reads then."""
    digest = hashlib.sha256()
    files = [TRAINER / "__init__.py"]
    for package in RUN_PACKAGES:
        files += sorted(p for p in (TRAINER / package).rglob("*") if p.suffix in (".py", ".xml"))
    for path in files:
        relative = path.relative_to(TRAINER).as_posix()
        if relative in READ_ONLY or "__pycache__" in relative:
            continue
        digest.update(relative.encode() + b"\0" + _executed(path) + b"\0")
    for name in LIBRARIES:
        try:
            digest.update(f"{name}=={version(name)}\0".encode())
        except PackageNotFoundError:
            digest.update(f"{name} missing\0".encode())
    return digest.hexdigest()[:12]
