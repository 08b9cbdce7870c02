"""The code of an earlier commit beside the working tree, for benchmarks that time the old and
the new code side by side in one run on the same machine: `git archive REV` unpacked into a
temporary folder, and a runner that starts Python with one tree or the other first on its path.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def checkout(rev: str) -> Iterator[Path]:
    """The tree of commit `rev` in a temporary folder (removed afterwards)."""
    data = subprocess.run(
        ["git", "archive", "--format=tar", rev], cwd=ROOT, capture_output=True, check=True
    ).stdout
    with tempfile.TemporaryDirectory(prefix=f"micad-{rev[:8]}-") as tmp:
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(tmp, filter="data")
        yield Path(tmp)


def run_python(tree: Path, args: list[str], **kwargs) -> subprocess.CompletedProcess:
    """`python ARGS` with `tree` (its plans/, runtime/ ...) imported instead of the installed
    working tree, run in `tree`."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run(
        [sys.executable, *args], cwd=tree, env=env, capture_output=True, text=True, **kwargs
    )


PACKAGES = ("plans", "runtime", "drivers", "calibration")


def compile_tree(tree: Path) -> None:
    """Write the bytecode of `tree`'s packages, as installing them does (`make` compiles the
    working tree): timings then never include compiling the project's own modules, which an
    environment with PYTHONDONTWRITEBYTECODE set would otherwise redo in every process."""
    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", *PACKAGES],
        cwd=tree,
        check=True,
        capture_output=True,
    )
