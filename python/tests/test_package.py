"""The package as a user meets it: the type stubs cover the module, the example runs."""

import ast
import subprocess
import sys
import types

import labc
from conftest import PYTHON


def stub_names():
    tree = ast.parse((PYTHON / "labc.pyi").read_text())
    names = {}
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            members = {
                n.name if isinstance(n, ast.FunctionDef) else n.target.id
                for n in getattr(node, "body", [])
                if isinstance(n, ast.FunctionDef)
                or (isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name))
            }
            names[node.name] = members
        elif isinstance(node, ast.AnnAssign):
            names[node.target.id] = set()
    return names


def test_the_stubs_cover_every_public_name():
    stubs = stub_names()
    public = {
        n
        for n in dir(labc)
        if not n.startswith("_") and not isinstance(getattr(labc, n), types.ModuleType)
    } | {"__version__"}
    assert public <= set(stubs), public - set(stubs)
    for cls in ("Model", "Controller", "CheckResult", "Run"):
        members = {n for n in dir(getattr(labc, cls)) if not n.startswith("_")}
        assert members <= stubs[cls], (cls, members - stubs[cls])


def test_every_public_name_has_a_docstring():
    for name in dir(labc):
        if name.startswith("_") or isinstance(getattr(labc, name), types.ModuleType):
            continue
        item = getattr(labc, name)
        if callable(item):
            assert (item.__doc__ or "").strip(), name


def test_the_example_runs(tmp_path):
    done = subprocess.run(
        [sys.executable, str(PYTHON / "examples" / "unicycle.py"), str(tmp_path / "eight.png")],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
        env={"MPLBACKEND": "Agg", "PATH": ""},
    )
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "(stable)" in out and "cost (45)" in out
    # The robot is on the eight after settling: within a centimetre.
    mm = float(out.split("largest error after 10 s: ")[1].split(" mm")[0])
    assert mm < 10.0


def test_the_readmes_python_runs():
    """The README's Python block, run from the repository's root."""
    readme = (PYTHON.parent / "README.md").read_text()
    block = readme.split("```python\n", 1)[1].split("```", 1)[0]
    done = subprocess.run(
        [sys.executable, "-c", block],
        capture_output=True,
        text=True,
        check=False,
        cwd=PYTHON.parent,
    )
    assert done.returncode == 0, done.stderr
