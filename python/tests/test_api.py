"""The Python API's surface: type stubs agree with the module (mypy's
stubtest), every public object has a docstring, and the defaults shown in
signatures are the CLI's."""

import inspect
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import polylight
import polylight.distributed


def test_stubs_match_the_module():
    pytest.importorskip("mypy")
    p = subprocess.run([sys.executable, "-m", "mypy.stubtest", "polylight._polylight"], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def public_objects():
    for name in polylight.__all__:
        obj = getattr(polylight, name)
        if inspect.isclass(obj):
            yield name, obj
            for attr, member in vars(obj).items():
                if not attr.startswith("_"):
                    yield f"{name}.{attr}", member
        elif callable(obj):
            yield name, obj


@pytest.mark.parametrize("name, obj", list(public_objects()))
def test_everything_public_has_a_docstring(name, obj):
    doc = inspect.getdoc(obj)
    assert doc and len(doc.split()) >= 3, name


@pytest.mark.parametrize("name", polylight.distributed.__all__)
def test_everything_public_in_distributed_has_a_docstring(name):
    obj = getattr(polylight.distributed, name)
    if callable(obj):
        doc = inspect.getdoc(obj)
        assert doc and len(doc.split()) >= 3, name
    else:
        assert "#: " in inspect.getsource(polylight.distributed).split(f"\n{name} =")[0].rsplit("\n\n", 1)[-1], name


def test_distributed_type_checks():
    """polylight.distributed type-checks against the native module's stubs
    (every definition annotated; Dask's own API is largely unannotated)."""
    pytest.importorskip("mypy")
    flags = ["--disallow-untyped-defs", "--disallow-incomplete-defs", "--disallow-any-generics", "--warn-unused-ignores"]
    p = subprocess.run(
        [sys.executable, "-m", "mypy", *flags, "-p", "polylight.distributed"],
        capture_output=True, text=True,
    )
    assert p.returncode == 0, p.stdout + p.stderr


def test_module_docstring():
    assert "polylight" in polylight.__doc__ and polylight._polylight.__doc__


def cli_default(cli, command, flag):
    """The `[default: …]` of `flag` in `polylight COMMAND --help`."""
    text = cli(command, "--help").stdout
    block = text[text.index(flag):]
    return re.search(r"\[default: ([^;\]]+)", block).group(1)


@pytest.mark.parametrize(
    "param, flag",
    [("resolution", "--resolution"), ("threshold", "--threshold"), ("refine_threshold", "--refine-threshold"),
     ("mode", "--mode"), ("supersampling", "--supersampling")],
)
def test_precompute_defaults_are_the_clis(cli, param, flag):
    default = inspect.signature(polylight.Scene.precompute).parameters[param].default
    assert str(default) == cli_default(cli, "precompute", flag)


@pytest.mark.parametrize(
    "param, flag",
    [("order", "--order"), ("spp", "--spp"), ("pixel_filter", "--pixel-filter"), ("seed", "--seed"),
     ("visibility", "--visibility"), ("shading", "--shading"), ("shadow_rays", "--shadow-rays")],
)
def test_render_defaults_are_the_clis(cli, param, flag):
    default = inspect.signature(polylight.Scene.render).parameters[param].default
    assert str(default) == cli_default(cli, "render", flag)


def test_methods_are_the_engines_and_the_stubs_and_cli_list_them(cli):
    names = [name for name, _ in polylight.METHODS]
    roles = dict(polylight.METHODS)
    assert names[0] == "reference" and roles["reference"] == "reference"
    assert roles["bspvt"] == "proposed" and roles["wang"] == "baseline" and roles["unshadowed"] == "floor"
    assert roles["ratio"] == "baseline" and roles["hybrid"] == "proposed"
    stub = (Path(polylight.__file__).parent / "_polylight.pyi").read_text()

    def literal(name):
        body = re.search(rf"^{name} = Literal\[(.*?)\]$", stub, re.M).group(1)
        return [s.strip().strip('"') for s in body.split(",")]

    assert literal("_Method") == names
    assert literal("_ShMethod") == names[1:]
    # `polylight render --method` accepts exactly these.
    help_text = cli("render", "--help").stdout
    block = help_text[help_text.index("--method"):]
    values = re.search(r"\[possible values: ([^\]]+)\]", block).group(1)
    assert [v.strip() for v in values.split(",")] == names


def test_render_without_keywords_is_the_cli_without_flags(cli, tmp_path, blocker_precomputed):
    # The defaults as they act, not as the signature says: every keyword left
    # out renders what `polylight render` renders with every flag left out.
    s = polylight.Scene.load(blocker_precomputed)
    for method in ("bspvt", "reference"):
        out = tmp_path / f"{method}.exr"
        cli("render", blocker_precomputed, "--method", method, "-o", out, "-q")
        img = s.render(method, progress=False)
        ref = polylight._read_exr(out)
        img[..., 3] = np.clip(img[..., 3], 0.0, 1.0)
        np.testing.assert_array_equal(img, ref, err_msg=method)
