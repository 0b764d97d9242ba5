"""The code is lint-clean and formatted under the ruff configuration in pyproject.toml
(``ruff check .`` and ``ruff format --check .`` from the repository root), so CI
(``make test``) enforces it."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "args", [("check", "."), ("format", "--check", ".")], ids=["check", "format"]
)
def test_ruff_finds_nothing_to_fix(args):
    r = subprocess.run(
        [sys.executable, "-m", "ruff", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert r.returncode == 0, (
        f"ruff {' '.join(args)} exited {r.returncode}; fix what it reports "
        f"(`ruff check --fix .`, `ruff format .`):\n{r.stdout}{r.stderr}"
    )
