"""Bad input becomes ValueError, a missing file FileNotFoundError, anything
else polylight.Error — with the message the CLI prints (after `error: `)."""

import math

import numpy as np
import pytest

import polylight
from conftest import copy_blocker


def cli_error(cli, *args):
    p = cli(*args, check=False)
    assert p.returncode != 0, p.stdout
    return p.stderr.strip().splitlines()[-1].removeprefix("error: ")


def test_missing_scene_file(cli, tmp_path):
    missing = tmp_path / "none.toml"
    with pytest.raises(FileNotFoundError) as e:
        polylight.Scene.load(missing)
    assert str(e.value) == cli_error(cli, "render", missing, "--method", "bspvt", "-o", tmp_path / "x.exr")


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("fov_y = 45.0", "fov_y = 45.0\nfocus = 1.0", "unknown field `focus`"),
        ('file = "blocker_square.obj"', 'file = "no_such.obj"', "does not exist"),
        ("radiance = [4.0, 4.0, 4.0]", "radiance = [4.0, -4.0, 4.0]", "must be finite and non-negative"),
        ('type = "lambert"\nalbedo = [0.3', 'type = "plastic"\nalbedo = [0.3', "plastic"),
    ],
)
def test_invalid_scene_file(cli, tmp_path, old, new, message):
    scene = copy_blocker(tmp_path / "s")
    text = scene.read_text()
    assert old in text
    scene.write_text(text.replace(old, new))
    with pytest.raises(polylight.Error, match=message) as e:
        polylight.Scene.load(scene)
    assert f"{scene}:" in str(e.value)  # file:line:col
    assert str(e.value) == cli_error(cli, "render", scene, "--method", "bspvt", "-o", tmp_path / "x.exr")


def test_sh_method_without_precomputation(cli, blocker, tmp_path):
    s = polylight.Scene.load(blocker)
    with pytest.raises(FileNotFoundError, match="run `polylight precompute") as e:
        s.render("bspvt", progress=False)
    assert str(e.value) == cli_error(cli, "render", blocker, "--method", "bspvt", "-o", tmp_path / "x.exr")
    with pytest.raises(FileNotFoundError):
        s.frame("wang")
    # unshadowed needs none
    assert s.render("unshadowed", progress=False).shape == (48, 64, 4)


def test_corrupt_and_foreign_caches(cli, blocker, tmp_path):
    blocker.with_suffix(".bspvt").write_bytes(b"not a cache at all")
    with pytest.raises(polylight.Error) as e:
        polylight.Scene.load(blocker).render("bspvt", progress=False)
    assert str(e.value) == cli_error(cli, "render", blocker, "--method", "bspvt", "-o", tmp_path / "x.exr")
    # precompute() replaces an unusable file and says why.
    r = polylight.Scene.load(blocker).precompute(resolution=8, progress=False)
    assert r["cached"] is False and r["replaced"]


def test_wang_needs_sh_visibility_of_the_order(cli, blocker, tmp_path):
    cli("precompute", blocker, "--resolution", "8", "--sh-orders", "2", "-q")
    s = polylight.Scene.load(blocker)
    s.render("wang", 2, progress=False)
    with pytest.raises(polylight.Error, match="--sh-orders 3") as e:
        s.render("wang", 3, progress=False)
    assert str(e.value) == cli_error(cli, "render", blocker, "--method", "wang", "--order", "3", "-o",
                                     tmp_path / "x.exr")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return polylight.Scene.load(copy_blocker(tmp_path_factory.mktemp("s")))


QUAD = [[-0.5, 1.5, -0.5], [0.5, 1.5, -0.5], [0.5, 1.5, 0.5], [-0.5, 1.5, 0.5]]


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda s: s.render("path tracing"), "unknown method `path tracing` \\(expected reference, bspvt, wang"),
        (lambda s: s.frame("reference"), "use render\\(\"reference\"\\)"),
        (lambda s: s.render("unshadowed", order=0), "order must be between 1 and 24, got 0"),
        (lambda s: s.render("unshadowed", order=25), "order must be between 1 and 24, got 25"),
        (lambda s: s.frame("unshadowed", 99), "order must be between 1 and 24, got 99"),
        (lambda s: s.render("reference", spp=15), "spp: samples per pixel must be a positive perfect square"),
        (lambda s: s.render("reference", spp=0), "spp: "),
        (lambda s: s.render("unshadowed", pixel_samples=3), "pixel_samples: pixel samples must be a perfect square"),
        (lambda s: s.render("unshadowed", edge_samples=8), "edge_samples: edge samples must be 0 or a perfect square"),
        (lambda s: s.render("unshadowed", pixel_filter="tent"), "pixel_filter: unknown pixel filter `tent`"),
        (lambda s: s.render("reference", spp=4, visibility="x"), "visibility: unknown visibility `x`"),
        (lambda s: s.set_light(1, QUAD, [1, 1, 1]), "light index 1 is out of range \\(1 lights\\)"),
        (lambda s: s.set_light(0, [[0, 0, 0], [1, 0, 0]], [1, 1, 1]), "light 0: .*at least 3 vertices, got 2"),
        (lambda s: s.set_light(0, np.array(QUAD)[:, :2], [1, 1, 1]), "vertices must have shape \\(n, 3\\)"),
        (lambda s: s.set_light(0, [[0, 0, 0], [1, 0, math.nan], [0, 0, 1]], [1, 1, 1]), "light 0: vertex 1 .* not finite"),
        (lambda s: s.set_light(0, [[0, 0, 0], [1, 0, 0], [1, 0.5, 1], [0, 0, 1]], [1, 1, 1]), "not planar"),
        (lambda s: s.set_light(0, QUAD, [1, -1, 1]), "light 0: radiance .* must be finite and non-negative"),
        (lambda s: s.set_light(0, QUAD, [1, math.inf, 1]), "radiance must be finite"),
        (lambda s: s.set_light(0, QUAD, [1, 1]), "radiance must be three numbers"),
        (lambda s: s.set_camera([0, 1, 0], [0, 1, 0], [0, 1, 0], 45), "camera: eye and target coincide"),
        (lambda s: s.set_camera([0, 1, 1], [0, 0, 0], [0, 1, 0], 0), "camera: fov_y must be in \\(0, 180\\)"),
        (lambda s: s.set_camera([0, 1, 1], [0, 0, 0], [0, 1, 0], 45, width=0), "camera: image size"),
        (lambda s: s.set_camera([0, math.nan, 1], [0, 0, 0], [0, 1, 0], 45), "eye must be finite"),
        (lambda s: s.precompute(sh_orders=[17], progress=False), "sh_orders: every order must be between 1 and 16"),
        (lambda s: s.precompute(mode="guess", progress=False), "mode: "),
        (lambda s: s.precompute(resolution=0, progress=False), "resolution"),
        (lambda s: s.precompute(refine=True, refine_threshold=-1.0, progress=False), "refine_threshold: refinement threshold must be a finite number ≥ 0, got -1"),
        (lambda s: s.precompute(refine_steps=9, progress=False), "refine_steps: expected 0 ..= 8 bisection steps, got 9"),
        (lambda s: s.precompute_shard(0, 2, refine_steps=9), "refine_steps: expected 0 ..= 8"),
    ],
)
def test_bad_arguments_are_value_errors(scene, call, message):
    with pytest.raises(ValueError, match=message):
        call(scene)


def test_failed_calls_leave_the_scene_usable(scene):
    for bad in ([[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [1, 0, 0], [2, 0, 0]]):
        with pytest.raises(ValueError):
            scene.set_light(0, bad, [1, 1, 1])
    np.testing.assert_array_equal(scene.lights[0]["vertices"], QUAD)
    assert scene.render("unshadowed", progress=False)[..., :3].max() > 0


def test_error_is_an_exception_class():
    assert issubclass(polylight.Error, Exception) and polylight.Error.__module__ == "polylight"
    assert not issubclass(polylight.Error, (ValueError, FileNotFoundError))
