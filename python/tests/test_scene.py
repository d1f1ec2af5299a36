"""polylight.Scene against the CLI on the same inputs: images equal to the
last bit (the CLI's EXR is lossless float32), the same visibility cache
files, and the interactive calls (set_light, set_camera, frame) equal to
re-rendering an edited scene file with the CLI."""

import shutil

import numpy as np
import pytest

import polylight
from conftest import copy_blocker

LIGHT = "vertices = [[-0.5, 1.5, -0.5], [0.5, 1.5, -0.5], [0.5, 1.5, 0.5], [-0.5, 1.5, 0.5]]"
RADIANCE = "radiance = [4.0, 4.0, 4.0]"
EYE = "eye = [0.0, 2.2, 2.4]"


def cli_render(cli, scene, tmp_path, *args):
    out = tmp_path / "cli.exr"
    cli("render", scene, *args, "-o", out, "-q")
    return polylight._read_exr(out)


# Gaussian-filtered alpha can exceed 1 by an ulp of float32 (see as_read_back).
ALPHA_SLACK = 1e-6


def as_read_back(img):
    """`img` as polylight's EXR reader returns it: alpha clamped to [0, 1].
    (Gaussian-filtered alpha can exceed 1 by an ulp — the filter weights'
    rounding, an engine matter — and the reader clamps it.)"""
    out = img.copy()
    out[..., 3] = np.clip(out[..., 3], 0.0, 1.0)
    return out


def edited(scene, tmp_path, name, *replacements):
    """A copy of `scene` (beside the same meshes) with text replaced."""
    dest = copy_blocker(tmp_path / name)
    text = scene.read_text()
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new)
    dest.write_text(text)
    return dest


@pytest.mark.parametrize(
    "method, order, film",
    [
        ("bspvt", 4, []),
        ("bspvt", 8, []),
        ("unshadowed", 4, []),
        ("wang", 4, []),
        ("wang", 2, []),
        ("bspvt", 4, ["--pixel-filter", "gaussian", "--pixel-samples", "9"]),
        ("bspvt", 3, ["--pixel-filter", "point"]),
        ("bspvt", 4, ["--pixel-filter", "box", "--pixel-samples", "4", "--edge-samples", "0"]),
        ("bspvt", 4, ["--pixel-filter", "box", "--pixel-samples", "1", "--edge-samples", "16"]),
    ],
)
def test_sh_methods_match_cli(cli, blocker_precomputed, tmp_path, method, order, film):
    want = cli_render(cli, blocker_precomputed, tmp_path, "--method", method, "--order", order, *film)
    kwargs = {}
    if film:
        kwargs["pixel_filter"] = film[1]
    if len(film) > 2:
        kwargs["pixel_samples"] = int(film[3])
    if len(film) > 4:
        kwargs["edge_samples"] = int(film[5])
    got = polylight.Scene.load(blocker_precomputed).render(method, order, progress=False, **kwargs)
    assert got.shape == (48, 64, 4) and got.dtype == np.float32
    assert got[..., 3].max() == pytest.approx(1.0, abs=ALPHA_SLACK) and got[..., :3].max() > 0.1  # not empty
    np.testing.assert_array_equal(as_read_back(got), want)


@pytest.mark.parametrize(
    "cli_args, kwargs",
    [
        (["--spp", "16"], dict(spp=16)),
        (["--spp", "9", "--seed", "3", "--visibility", "light"], dict(spp=9, seed=3, visibility="light")),
        (["--spp", "4", "--per-vertex"], dict(spp=4, per_vertex=True)),
        (["--spp", "4", "--pixel-filter", "point"], dict(spp=4, pixel_filter="point")),
    ],
)
def test_reference_matches_cli(cli, blocker, tmp_path, cli_args, kwargs):
    want = cli_render(cli, blocker, tmp_path, "--method", "reference", *cli_args)
    got = polylight.Scene.load(blocker).render("reference", progress=False, **kwargs)
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(
    "py_kwargs, cli_args",
    [
        (dict(), []),
        (dict(resolution=8, threshold=1e-2, sh_orders=(2, 3)), ["--resolution", "8", "--threshold", "0.01",
                                                                "--sh-orders", "2,3"]),
        (dict(resolution=8, refine=True, max_vertices=400), ["--resolution", "8", "--refine", "--max-vertices", "400"]),
        (dict(resolution=8, mode="exact"), ["--resolution", "8", "--mode", "exact"]),
        (dict(resolution=8, refine_steps=0), ["--resolution", "8", "--refine-steps", "0"]),
        (dict(resolution=8, refine_steps=4), ["--resolution", "8", "--refine-steps", "4"]),
    ],
)
def test_precompute_writes_the_clis_cache(cli, tmp_path, py_kwargs, cli_args):
    a = copy_blocker(tmp_path / "python")
    b = copy_blocker(tmp_path / "cli")
    s = polylight.Scene.load(a)
    r = s.precompute(progress=False, **py_kwargs)
    assert r["cached"] is False and r["replaced"] is None and r["seconds"] > 0
    assert r["cache"] == a.with_suffix(".bspvt") == s.cache_path
    assert r["points"] == s.num_points
    assert (r["points"] > s.num_vertices) == bool(py_kwargs.get("refine"))
    cli("precompute", b, *cli_args, "-q")
    assert a.with_suffix(".bspvt").read_bytes() == b.with_suffix(".bspvt").read_bytes()
    # Loaded again, the file is used, not recomputed.
    again = polylight.Scene.load(a).precompute(progress=False, **py_kwargs)
    assert again["cached"] is True and again["seconds"] == 0.0
    # And the CLI renders from the Python-made file what the bindings render.
    np.testing.assert_array_equal(s.render("bspvt", progress=False), cli_render(cli, a, tmp_path, "--method", "bspvt"))


def test_precompute_replaces_a_stale_cache(tmp_path, cli):
    scene = copy_blocker(tmp_path / "s")
    cli("precompute", scene, "--resolution", "8", "-q")
    r = polylight.Scene.load(scene).precompute(resolution=16, progress=False)
    assert r["cached"] is False, r
    # The reason names what changed: the resolution, 8 → 16.
    assert r["replaced"] and "precomputed with R=8 " in r["replaced"] and "but R=16 " in r["replaced"], r


def test_precompute_to_another_file(tmp_path, blocker):
    other = tmp_path / "elsewhere.bspvt"
    s = polylight.Scene.load(blocker)
    s.precompute(resolution=8, progress=False, cache=other)
    assert other.is_file() and not blocker.with_suffix(".bspvt").exists()
    # render() uses the loaded visibility; a fresh scene needs to be told where it is.
    s.render("bspvt", progress=False)
    with pytest.raises(FileNotFoundError):
        polylight.Scene.load(blocker).render("bspvt", progress=False)
    polylight.Scene.load(blocker).render("bspvt", progress=False, cache=other)


def test_moved_light_matches_cli_of_the_edited_scene(cli, blocker, tmp_path):
    s = polylight.Scene.load(blocker)
    s.precompute(resolution=8, progress=False)
    s.render("bspvt", progress=False)  # warm: the light cache holds the old light
    moved = [[-0.3, 1.2, -0.6], [0.7, 1.2, -0.6], [0.7, 1.2, 0.4], [-0.3, 1.2, 0.4]]
    s.set_light(0, moved, [3.0, 2.0, 1.0])
    got = s.render("bspvt", progress=False)
    scene2 = edited(
        blocker,
        tmp_path,
        "moved",
        (LIGHT, "vertices = " + str(moved)),
        (RADIANCE, "radiance = [3.0, 2.0, 1.0]"),
    )
    cli("precompute", scene2, "--resolution", "8", "-q")  # same geometry: the same trees
    np.testing.assert_array_equal(got, cli_render(cli, scene2, tmp_path, "--method", "bspvt"))
    assert s.lights[0]["radiance"] == (3.0, 2.0, 1.0)
    np.testing.assert_array_equal(s.lights[0]["vertices"], moved)


def test_moved_camera_matches_cli_of_the_edited_scene(cli, blocker_precomputed, tmp_path):
    s = polylight.Scene.load(blocker_precomputed)
    s.render("bspvt", progress=False)
    s.set_camera([1.5, 1.8, 2.0], [0.1, 0.0, -0.1], [0, 1, 0], 40.0, width=40, height=30)
    got = s.render("bspvt", progress=False)
    assert got.shape == (30, 40, 4) and (s.width, s.height) == (40, 30)
    scene2 = edited(
        blocker_precomputed,
        tmp_path,
        "camera",
        (EYE, "eye = [1.5, 1.8, 2.0]"),
        ("target = [0.0, 0.0, 0.0]", "target = [0.1, 0.0, -0.1]"),
        ("fov_y = 45.0", "fov_y = 40.0"),
        ("width = 64", "width = 40"),
        ("height = 48", "height = 30"),
    )
    shutil.copy(blocker_precomputed.with_suffix(".bspvt"), scene2.with_suffix(".bspvt"))
    np.testing.assert_array_equal(got, cli_render(cli, scene2, tmp_path, "--method", "bspvt"))


def test_frame_is_incremental_and_image_equals_render(blocker_precomputed):
    s = polylight.Scene.load(blocker_precomputed)
    first = s.frame("bspvt", 4)
    assert isinstance(first, polylight.FrameStats)
    assert first.visible_points == first.light_points > 0 and first.primary_s > 0 and first.pieces > 0
    again = s.frame("bspvt", 4)
    assert again.light_points == 0 and again.primary_s == 0.0 and again.visible_points == first.visible_points
    img = s.image()
    assert s.shading == "vertex", "frames default to vertex shading"
    fresh = polylight.Scene.load(blocker_precomputed)
    np.testing.assert_array_equal(img, fresh.render("bspvt", 4, shading="vertex", progress=False))
    # render's default, pixel shading, stays set; switching is a view step.
    pixel = fresh.render("bspvt", 4, progress=False)
    assert fresh.shading == "pixel"
    s.shading = "pixel"
    assert s.frame("bspvt", 4).light_points == 0
    np.testing.assert_array_equal(s.image(), pixel)
    with pytest.raises(ValueError, match="shading"):
        s.shading = "per-texel"
    s.shading = "vertex"
    # Radiance only: no light step. New polygon: every visible point again.
    light = s.lights[0]
    s.set_light(0, light["vertices"], [1.0, 1.0, 1.0])
    assert s.frame("bspvt", 4).light_points == 0
    # Radiance 4 → 1: a power-of-two scale commutes with every rounding, so exactly a quarter.
    np.testing.assert_array_equal(s.image()[..., :3], img[..., :3] / 4.0)
    s.set_light(0, light["vertices"] + [0.1, 0.0, 0.0], [1.0, 1.0, 1.0])
    assert s.frame("bspvt", 4).light_points == first.visible_points
    # Radiance per shading point; zero where unseen.
    rad = s.radiance()
    assert rad.shape == (s.num_points, 3) and rad.dtype == np.float32
    seen = s.visible_points()
    assert seen.dtype == np.uint32 and len(seen) == first.visible_points
    assert np.all(rad[np.setdiff1d(np.arange(s.num_points), seen)] == 0)
    # A camera change needs a frame before the image.
    s.set_camera([0, 2.0, 2.5], [0, 0, 0], [0, 1, 0], 45.0)
    with pytest.raises(polylight.Error, match="call frame"):
        s.image()
    assert s.frame("bspvt", 4).primary_s > 0
    assert s.image().shape == (48, 64, 4)


def test_scene_properties(blocker_precomputed):
    s = polylight.Scene.load(blocker_precomputed, threads=1)
    assert s.threads == 1 and s.path == blocker_precomputed
    assert (s.width, s.height, s.num_vertices, s.num_points) == (64, 48, 298, 298)
    assert s.num_triangles == 520 and not s.has_visibility
    assert s.material_notes == ["grey: lambert albedo [0.3, 0.3, 0.3]", "white: lambert albedo [0.8, 0.8, 0.8]"]
    assert len(s.lights) == 1 and s.lights[0]["two_sided"] is False
    s.frame("bspvt")
    assert s.has_visibility
    assert "blocker.toml" in repr(s) and "298 points" in repr(s)


def test_light_warnings_name_the_geometry_behind_a_light(tmp_path):
    scene = copy_blocker(tmp_path / "s")
    assert polylight.Scene.load(scene).light_warnings == []
    # The floor again, as a ceiling 0.5 above the (downward) light.
    text = scene.read_text() + '\n[[meshes]]\nfile = "blocker_floor.obj"\nmaterial = "white"\ntranslate = [0.0, 2.0, 0.0]\n'
    room = tmp_path / "s" / "room.toml"
    room.write_text(text)
    (warning,) = polylight.Scene.load(room).light_warnings
    assert warning.startswith("light 1 has geometry behind it: mesh 3 (blocker_floor.obj, material `white`), 0.500 behind"), warning
