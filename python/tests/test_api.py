"""The Python API's surface: type stubs agree with the module (mypy's
stubtest), every public object has a docstring, and the defaults shown in
signatures are the CLI's."""

import inspect
import re
import subprocess
import sys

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
     ("visibility", "--visibility"), ("shading", "--shading")],
)
def test_render_defaults_are_the_clis(cli, param, flag):
    default = inspect.signature(polylight.Scene.render).parameters[param].default
    assert str(default) == cli_default(cli, "render", flag)
