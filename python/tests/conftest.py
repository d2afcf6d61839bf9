"""Shared helpers: the repository's folders and the `labc` command-line tool."""

import os
import pathlib
import shutil
import subprocess

import pytest

PYTHON = pathlib.Path(__file__).resolve().parent.parent
REPO = PYTHON.parent


def labc_cli():
    """The `labc` binary: $LABC_BIN, else the workspace's debug or release build."""
    given = os.environ.get("LABC_BIN")
    if given:
        return given
    for profile in ("debug", "release"):
        path = REPO / "target" / profile / "labc"
        if path.exists():
            return str(path)
    return shutil.which("labc")


@pytest.fixture(scope="session")
def cli():
    """Runs the `labc` command line and returns its standard output."""
    path = labc_cli()
    if path is None:
        pytest.skip("no `labc` binary: build it with `cargo build --bin labc` or set LABC_BIN")

    def run(*args, status=0):
        done = subprocess.run(
            [path, *map(str, args)], cwd=REPO, capture_output=True, text=True, check=False
        )
        assert done.returncode == status, done.stderr
        return done.stdout

    return run
