"""examples/relight.py: its tone map gives the CLI's PNG bytes, and a short
run writes frames equal to rendering the same light positions directly."""

import importlib.util
import math
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest

import polylight
from conftest import REPO, copy_blocker

EXAMPLE = REPO / "examples" / "relight.py"


@pytest.fixture(scope="module")
def relight():
    spec = importlib.util.spec_from_file_location("relight", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def png_rgb8(path):
    """An 8-bit RGB PNG as uint8 (matplotlib reads 8-bit PNGs as v / 255)."""
    v = matplotlib.image.imread(path)[..., :3]
    return np.round(v * 255.0).astype(np.uint8)


@pytest.mark.parametrize("exposure", [0.0, -1.5, 2.0])
def test_tonemap_gives_the_clis_png(cli, blocker_precomputed, tmp_path, relight, exposure):
    exr = tmp_path / "b.exr"
    cli("render", blocker_precomputed, "--method", "bspvt", "--exposure", exposure, "-o", exr, "-q")
    mine = relight.tonemap(polylight._read_exr(exr), exposure)
    assert mine.dtype == np.uint8 and mine.shape == (48, 64, 3) and 0 < mine.max()
    np.testing.assert_array_equal(mine, png_rgb8(exr.with_suffix(".png")))


def test_short_run_writes_the_frames(tmp_path, relight):
    scene = copy_blocker(tmp_path / "s")
    out = tmp_path / "out"
    p = subprocess.run(
        [sys.executable, EXAMPLE, "--scene", scene, "--frames", "4", "--width", "64", "-o", out],
        capture_output=True, text=True, timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert "4 frames" in p.stdout
    for name in ["frame_00.png", "frame_03.png", "frames.png", "frame_times.png"]:
        assert (out / name).is_file(), name
    # Frame 1 is the light a quarter of the way round, from a fresh scene.
    s = polylight.Scene.load(scene)
    s.set_camera(**relight.CAMERA, width=64, height=48)
    light = s.lights[0]
    s.set_light(0, relight.light_at(2.0 * math.pi / 4, light["vertices"]), light["radiance"])
    want = relight.tonemap(s.render("bspvt", 4, progress=False))
    np.testing.assert_array_equal(png_rgb8(out / "frame_01.png"), want)
