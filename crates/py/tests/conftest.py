"""Shared fixtures: the repository's root and the `pwlctl` binary to compare with."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def repo(*parts: str) -> Path:
    """A path inside the repository."""
    return REPO.joinpath(*parts)


@pytest.fixture(scope="session")
def cli():
    """A function running the `pwlctl` binary: `cli(*args) -> CompletedProcess`.

    The binary is `$PWLCTL_BIN` (set by `.ci/run`, which builds it first; a path that does not
    exist fails the tests), else `target/release/pwlctl` of the checkout, else `pwlctl` on the
    PATH; without any of them the CLI comparisons are skipped."""
    path = os.environ.get("PWLCTL_BIN")
    if path:
        if not Path(path).is_file():
            pytest.fail(f"PWLCTL_BIN={path} does not exist")
    else:
        cand = repo("target", "release", "pwlctl")
        path = str(cand) if cand.is_file() else shutil.which("pwlctl")
    if not path:
        pytest.skip("no pwlctl binary (build it: cargo build --release -p pwlctl)")

    def run(*args: str, check: bool = True) -> subprocess.CompletedProcess:
        return subprocess.run(
            [path, *map(str, args)], cwd=REPO, capture_output=True, text=True, check=check
        )

    return run
