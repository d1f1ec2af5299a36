"""polylight.sh_polygon against `polylight sh polygon` (JSON floats are
printed shortest-round-trip, so equal bits mean equal arrays)."""

import json
import math

import numpy as np
import pytest

import polylight

POLYGONS = {
    "octant": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    "small quad": [[0.1, 0.1, 1.0], [-0.1, 0.1, 1.0], [-0.1, -0.1, 1.0], [0.1, -0.1, 1.0]],
    "tilted pentagon (unnormalised)": [
        [2.0 * math.cos(a) + 0.3, 2.0 * math.sin(a) - 0.2, 1.7] for a in np.linspace(0, 2 * math.pi, 6)[:-1]
    ],
    "below the equator": [[-0.3, 0.1, -1.0], [0.2, 0.3, -1.0], [0.3, -0.2, -1.0]],
}


# Band 0 of the octant against 4π/8 · Y_00: the zonal recurrence is exact but for rounding.
SOLID_ANGLE_RTOL = 1e-14


def cli_sh_polygon(cli, vertices, order):
    text = " ".join(",".join(repr(float(c)) for c in v) for v in vertices)
    out = cli("sh", "polygon", "--order", order, "--vertices", text).stdout
    return np.array(json.loads(out), dtype=np.float64)


@pytest.mark.parametrize("name", POLYGONS)
@pytest.mark.parametrize("order", [1, 4, 8, 24])
def test_matches_cli_bit_for_bit(cli, name, order):
    vertices = POLYGONS[name]
    got = polylight.sh_polygon(np.array(vertices), order)
    assert got.dtype == np.float64 and got.shape == (order * order,)
    np.testing.assert_array_equal(got, cli_sh_polygon(cli, vertices, order))


def test_band_zero_is_the_solid_angle_times_y00():
    # The octant covers 4π/8 sr; Y_00 = 1/(2√π).
    got = polylight.sh_polygon(POLYGONS["octant"], 1)
    assert got[0] == pytest.approx(0.5 * math.pi / (2.0 * math.sqrt(math.pi)), rel=SOLID_ANGLE_RTOL)


def test_accepts_lists_ints_float32_and_strided_views():
    ref = polylight.sh_polygon(np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]), 4)
    np.testing.assert_array_equal(polylight.sh_polygon([[1, 0, 0], [0, 1, 0], [0, 0, 1]], 4), ref)
    np.testing.assert_array_equal(polylight.sh_polygon(np.eye(3, dtype=np.float32), 4), ref)
    wide = np.zeros((3, 6))
    wide[:, ::2] = np.eye(3)
    np.testing.assert_array_equal(polylight.sh_polygon(wide[:, ::2], 4), ref)  # not contiguous


@pytest.mark.parametrize(
    "vertices, order, message",
    [
        (POLYGONS["octant"], 0, "order must be between 1 and 24, got 0"),
        (POLYGONS["octant"], 25, "order must be between 1 and 24, got 25"),
        ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 4, "needs at least 3 vertices, got 2"),
        ([[1.0, 0.0, 0.0], [0.0, math.nan, 0.0], [0.0, 0.0, 1.0]], 4, "vertex 2"),
        ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, math.inf]], 4, "must be finite"),
        ([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]], 4, r"vertices must have shape \(n, 3\), got \[3, 2\]"),
        ([1.0, 0.0, 0.0], 4, r"vertices must have shape \(n, 3\)"),
        ([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], 4, "clockwise"),
    ],
)
def test_bad_input_is_a_value_error(vertices, order, message):
    with pytest.raises(ValueError, match=message):
        polylight.sh_polygon(vertices, order)


def test_invalid_polygon_message_is_the_clis(cli):
    cw = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]
    p = cli("sh", "polygon", "--order", 2, "--vertices", "0,0,1 0,1,0 1,0,0", check=False)
    assert p.returncode != 0
    cli_message = p.stderr.strip().removeprefix("error: ").replace("invalid --vertices", "invalid vertices")
    with pytest.raises(ValueError) as e:
        polylight.sh_polygon(cw, 2)
    assert str(e.value) == cli_message
