"""polylight.Brdf: `project` against `polylight brdf project` (bit for bit),
`eval` against formulas written out here in numpy, `load` on MERL files the
CLI writes (`polylight brdf tabulate`)."""

import math

import numpy as np
import pytest

import polylight

# Small quadrature so the CLI and the bindings both finish in well under a second.
SMALL = dict(bins=9, n_theta=32, n_phi=64)

# Analytic BRDFs agree with the numpy formulas below to rounding.
FORMULA_RTOL = 1e-12

# A MERL table stores f_r / scale in f64 and multiplies back: exact to rounding
# (away from grazing angles, where cells of the MERL grid reach below the
# horizon and the tabulated Lambert is 0 there).
MERL_RTOL = 1e-12
MERL_MIN_COS = 0.2

# The CLI's θo in degrees is (t + ½)·(π/2)/bins converted; ours (t + ½)·90/bins.
DEGREES_RTOL = 1e-14

# ∫ (ρ/π) cos θ Y_00 over the hemisphere by the θ-Gauss–Legendre × φ-midpoint
# rule: exact but for rounding.
QUADRATURE_RTOL = 1e-12

# Normalising the inputs moves a direction by an ulp; a sharp GGX lobe turns
# that into a few ulps of f_r.
NORMALISE_RTOL = 1e-13


def directions(n, seed, lower=False):
    """`n` unit directions, in the upper hemisphere unless `lower`."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    if not lower:
        v[:, 2] = np.abs(v[:, 2]) + 1e-3
        v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v


def cli_table(cli_json, *args, order=4):
    """`polylight brdf project` as (bins, order·(order+1)/2, 3): its JSON has
    the full n² index k = l² + l + m (zeros for m < 0); keep m ≥ 0 at
    l·(l+1)/2 + m."""
    j = cli_json(
        "brdf", "project", *args, "--order", order, "--bins", SMALL["bins"],
        "--n-theta", SMALL["n_theta"], "--n-phi", SMALL["n_phi"],
    )
    full = np.array(j["coeffs"], dtype=np.float64)
    keep = [l * l + l + m for l in range(order) for m in range(l + 1)]
    # The m < 0 entries the CLI writes are zeros: nothing is dropped.
    assert not np.any(np.delete(full, keep, axis=1))
    return full[:, keep, :], np.array(j["theta_o_deg"])


@pytest.fixture(scope="session")
def lambert_merl(cli, tmp_path_factory):
    """A MERL file tabulated from Lambert albedo (0.2, 0.4, 0.6) by the CLI."""
    path = tmp_path_factory.mktemp("merl") / "lambert.binary.gz"
    cli("brdf", "tabulate", "--model", "lambert", "--albedo", "0.2,0.4,0.6", "-o", path)
    return path


def test_fruitwood_projection_matches_cli(cli_json):
    want, theta = cli_table(cli_json)  # no file: the fruitwood stand-in
    got = polylight.Brdf.builtin("fruitwood").project(4, **SMALL)
    assert got.shape == (9, 10, 3) and got.dtype == np.float64
    np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(theta, (np.arange(9) + 0.5) * 90.0 / 9, rtol=DEGREES_RTOL)


def test_merl_projection_matches_cli(cli_json, lambert_merl):
    want, _ = cli_table(cli_json, lambert_merl, order=6)
    got = polylight.Brdf.load(lambert_merl).project(6, **SMALL)
    np.testing.assert_array_equal(got, want)


def test_projection_is_the_same_for_any_thread_count():
    b = polylight.Brdf.builtin("ggx", roughness=0.3)
    np.testing.assert_array_equal(b.project(4, threads=1, **SMALL), b.project(4, threads=2, **SMALL))


def test_lambert_projection_band_zero_is_the_albedo_times_y00():
    # ∫ (ρ/π) cos θ Y_00 dω = ρ/(2√π) at every view bin.
    got = polylight.Brdf.builtin("lambert", albedo=(0.2, 0.5, 1.0)).project(2, **SMALL)
    np.testing.assert_allclose(got[:, 0, :], np.tile([0.2, 0.5, 1.0], (9, 1)) / (2 * math.sqrt(math.pi)),
                               rtol=QUADRATURE_RTOL)


def test_lambert_eval():
    albedo = np.array([0.2, 0.5, 1.0])
    b = polylight.Brdf.builtin("lambert", albedo=albedo)
    wi, wo = directions(50, 1, lower=True), directions(50, 2, lower=True)
    lit = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    want = np.where(lit[:, None], albedo / math.pi, 0.0)
    got = b.eval(wi, wo)
    assert got.shape == (50, 3) and got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=FORMULA_RTOL, atol=0)


def ggx_formula(wi, wo, alpha, fresnel):
    """Walter et al. 2007 GGX with the height-correlated Smith term (Heitz 2014)."""
    h = wi + wo
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    a2 = alpha * alpha
    d = a2 / (math.pi * (h[:, 2] ** 2 * (a2 - 1) + 1) ** 2)

    def lam(z):
        return 0.5 * (np.sqrt(1 + a2 * (1 - z * z) / (z * z)) - 1)

    g2 = 1 / (1 + lam(wi[:, 2]) + lam(wo[:, 2]))
    c = np.clip(np.sum(wi * h, axis=1), 0, 1)
    f = fresnel(c)
    return f * (d * g2 / (4 * wi[:, 2] * wo[:, 2]))[:, None]


def schlick(f0):
    f0 = np.asarray(f0)
    return lambda c: f0 + (1 - f0) * (1 - c[:, None]) ** 5


def conductor(eta, k):
    n = np.asarray(eta) + 1j * np.asarray(k)

    def f(c):
        c = c[:, None]
        cos_t = np.sqrt(1 - (1 - c * c) / (n * n))
        rs = (c - n * cos_t) / (c + n * cos_t)
        rp = (n * c - cos_t) / (n * c + cos_t)
        return 0.5 * (np.abs(rs) ** 2 + np.abs(rp) ** 2)

    return f


@pytest.mark.parametrize(
    "kwargs, fresnel",
    [
        (dict(roughness=0.3, specular=(0.9, 0.6, 0.3)), schlick((0.9, 0.6, 0.3))),
        (dict(), schlick((0.9, 0.6, 0.3))),  # the defaults: α 0.2, F0 (0.9, 0.6, 0.3)
        (dict(roughness=0.5, eta=(0.2, 0.9, 1.1), k=(3.9, 2.4, 2.2)), conductor((0.2, 0.9, 1.1), (3.9, 2.4, 2.2))),
    ],
)
def test_ggx_eval_matches_the_formula(kwargs, fresnel):
    b = polylight.Brdf.builtin("ggx", **kwargs)
    wi, wo = directions(200, 3), directions(200, 4)
    want = ggx_formula(wi, wo, kwargs.get("roughness", 0.2), fresnel)
    np.testing.assert_allclose(b.eval(wi, wo), want, rtol=FORMULA_RTOL, atol=0)


def test_eval_broadcasts_one_direction_and_normalises():
    b = polylight.Brdf.builtin("ggx", roughness=0.4)
    wi = directions(7, 5)
    wo = np.array([0.3, -0.1, 0.9])
    wo /= np.linalg.norm(wo)
    full = b.eval(wi, np.tile(wo, (7, 1)))
    np.testing.assert_array_equal(b.eval(wi, wo), full)
    np.testing.assert_array_equal(b.eval(np.tile(wo, (7, 1)), wi), b.eval(wo, wi))
    single = b.eval(wi[2], wo)
    assert single.shape == (3,)
    np.testing.assert_array_equal(single, full[2])
    np.testing.assert_allclose(b.eval(wi * 3.0, wo * 0.5), full, rtol=NORMALISE_RTOL)


def test_merl_eval_is_the_tabulated_lambert(lambert_merl):
    wi, wo = directions(300, 6), directions(300, 7)
    away_from_grazing = (wi[:, 2] > MERL_MIN_COS) & (wo[:, 2] > MERL_MIN_COS)
    wi, wo = wi[away_from_grazing], wo[away_from_grazing]
    for lookup in ("nearest", "trilinear"):
        b = polylight.Brdf.load(lambert_merl, lookup=lookup)
        assert "merl table" in b.describe() and lookup in b.describe()
        np.testing.assert_allclose(b.eval(wi, wo), np.tile([0.2, 0.4, 0.6], (len(wi), 1)) / math.pi, rtol=MERL_RTOL)


@pytest.mark.parametrize(
    "call, error, message",
    [
        (lambda: polylight.Brdf.builtin("velvet"), ValueError, "unknown built-in BRDF `velvet`"),
        (lambda: polylight.Brdf.builtin("lambert", roughness=0.1), ValueError, "takes no `roughness`"),
        (lambda: polylight.Brdf.builtin("fruitwood", albedo=(1, 1, 1)), ValueError, "takes no `albedo`"),
        (lambda: polylight.Brdf.builtin("lambert", albedo=(2, 0, 0)), ValueError, r"albedo must be in \[0, 1\]"),
        (lambda: polylight.Brdf.builtin("ggx", roughness=0.0), ValueError, r"roughness must be in \(0, 1\]"),
        (lambda: polylight.Brdf.builtin("ggx", eta=(1, 1, 1)), ValueError, "give either `specular`"),
        (lambda: polylight.Brdf.load("no/such.binary"), FileNotFoundError, "loading BRDF no/such.binary: cannot read"),
        (lambda: polylight.Brdf.load(__file__, lookup="cubic"), ValueError, "lookup: unknown"),
        (lambda: polylight.Brdf.load(__file__), polylight.Error, "header dimensions"),
        (lambda: polylight.Brdf.builtin("fruitwood").project(0), ValueError, "SH order must be between 1 and 24"),
        (lambda: polylight.Brdf.builtin("fruitwood").project(4, bins=0), ValueError, "bins must be at least 1"),
        (lambda: polylight.Brdf.builtin("fruitwood").eval([[0, 0, 1]], [[0, 0, 1], [0, 0, 1]]), ValueError,
         "wi has 1 rows but wo has 2"),
        (lambda: polylight.Brdf.builtin("fruitwood").eval([[0, 0, 1, 0]], [0, 0, 1]), ValueError,
         r"wi must have shape \(3,\) or \(n, 3\)"),
        (lambda: polylight.Brdf.builtin("fruitwood").eval([0, 0, 0], [0, 0, 1]), ValueError,
         "wi row 0 .* is not a finite non-zero direction"),
        (lambda: polylight.Brdf.builtin("fruitwood").eval([0, 0, 1], [0, math.nan, 1]), ValueError,
         "wo row 0 .* is not a finite non-zero direction"),
    ],
)
def test_bad_input(call, error, message):
    with pytest.raises(error, match=message):
        call()


def test_bad_merl_message_is_the_clis(cli):
    p = cli("brdf", "info", __file__, check=False)
    assert p.returncode != 0
    with pytest.raises(polylight.Error) as e:
        polylight.Brdf.load(__file__)
    assert str(e.value) == p.stderr.strip().removeprefix("error: ")
