"""The Python code of the repository passes ruff's pyflakes and syntax checks (pyproject.toml)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ruff = pytest.importorskip("ruff")
REPO = Path(__file__).resolve().parents[2]


def test_no_unused_imports_undefined_names_or_syntax_errors() -> None:
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", "."],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
