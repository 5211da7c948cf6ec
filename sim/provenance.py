"""Provenance of results and checkpoints: the source tree's git commit and file hashes.

The one implementation used by the benchmark manifest (bench.manifest), the training run's
manifest (policies.train) and the checkpoint check (policies.residual). It lives in sim/,
the lowest layer, so every package can import it.
"""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
"""The source tree (the directory that holds the packages)."""


def git_info(repo: Path = REPO) -> dict[str, Any]:
    """Commit and dirty flag (tracked files only) of the source tree; None where git is
    unavailable or ``repo`` is not a git checkout."""

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(
                ["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": None if status is None else bool(status)}


def file_sha256(path: str | Path) -> str:
    """sha256 hex digest of a file, or of a directory's files (relative names and contents,
    sorted). A file's digest is the plain sha256 of its bytes."""
    h = hashlib.sha256()
    p = Path(path)
    files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
    for f in files:
        if p.is_dir():
            h.update(str(f.relative_to(p)).encode() + b"\0")
        with open(f, "rb") as fh:
            while chunk := fh.read(1 << 20):
                h.update(chunk)
    return h.hexdigest()


__all__ = ["REPO", "file_sha256", "git_info"]
