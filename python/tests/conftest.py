"""Shared fixtures: the repository, the `polylight` CLI (the independent
computation the bindings are checked against) and scratch copies of the
committed blocker scene (scenes/blocker.toml, no external data)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"
BLOCKER_FILES = ("blocker.toml", "blocker_floor.obj", "blocker_square.obj")


def cli_path() -> Path:
    """The CLI binary: $POLYLIGHT_CLI, else target/release/polylight."""
    return Path(os.environ.get("POLYLIGHT_CLI", REPO / "target" / "release" / "polylight"))


@pytest.fixture(scope="session")
def cli():
    """Runs the CLI; returns (stdout, stderr). Raises on failure unless `check=False`."""
    exe = cli_path()
    if not exe.is_file():
        pytest.fail(f"no polylight CLI at {exe}: run `cargo build --release --locked -p polylight` (or set POLYLIGHT_CLI)")

    def run(*args, check=True, cwd=None):
        p = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, cwd=cwd)
        if check and p.returncode != 0:
            raise AssertionError(f"polylight {' '.join(map(str, args))} failed ({p.returncode}):\n{p.stderr}")
        return p

    return run


@pytest.fixture(scope="session")
def cli_json(cli, tmp_path_factory):
    """Runs a CLI command that writes JSON to a file and returns the parsed JSON."""

    def run(*args, flag="--json"):
        out = tmp_path_factory.mktemp("json") / "out.json"
        cli(*args, flag, out)
        return json.loads(out.read_text())

    return run


def copy_blocker(dest: Path, floor_cells: int = 0) -> Path:
    """Copies the blocker scene into `dest`; returns the scene file. With
    `floor_cells`, its floor is a grid of `floor_cells`² cells instead of
    16² ((floor_cells + 1)² vertices; the layout of scenes/make_blocker.py)."""
    dest.mkdir(parents=True, exist_ok=True)
    for f in BLOCKER_FILES:
        shutil.copy(SCENES / f, dest / f)
    if floor_cells:
        (dest / "blocker_floor.obj").write_text(floor_obj(floor_cells))
    return dest / "blocker.toml"


def floor_obj(n: int) -> str:
    """The blocker scene's floor (2 m on a side at y = 0, normal +y) as n × n cells."""
    out = [f"# {n} x {n}-cell floor"]
    out += [f"v {-1 + 2 * i / n:.6g} 0 {-1 + 2 * j / n:.6g}" for j in range(n + 1) for i in range(n + 1)]
    out.append("vn 0 1 0")
    idx = lambda i, j: j * (n + 1) + i + 1  # noqa: E731
    for j in range(n):
        for i in range(n):
            a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)
            out += [f"f {a}//1 {b}//1 {c}//1", f"f {a}//1 {c}//1 {d}//1"]
    return "\n".join(out) + "\n"


@pytest.fixture
def blocker(tmp_path) -> Path:
    """A fresh copy of the blocker scene (no caches)."""
    return copy_blocker(tmp_path / "scene")


@pytest.fixture(scope="session")
def blocker_precomputed(cli, tmp_path_factory) -> Path:
    """A copy of the blocker scene precomputed by the CLI (R = 16, SH
    visibility to order 4), shared by the tests that only read it."""
    scene = copy_blocker(tmp_path_factory.mktemp("blocker"))
    cli("precompute", scene, "--sh-orders", "4", "-q")
    return scene
