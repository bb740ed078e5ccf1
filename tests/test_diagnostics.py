"""The blister diagnostics against hand-built profiles (no PETSc: diagnostics.py is numpy).

Each expected value is computed independently: a closed form, a fine quadrature of the
continuous profile, or the moment of the nodes the profile was built to have in its region.
"""

import numpy as np
import pytest

from tsblister.diagnostics import Diagnostics

EPS, C = 0.01, 3.0


def grid1d(n=401, L=1.0, periodic=False):
    dx = 2 * L / (n if periodic else n - 1)
    return -L + dx * np.arange(n), Diagnostics((n,), (dx,), L, periodic, EPS, C, 0.1)


def cap(x, centre, height, width):
    """eps + a parabolic cap: h = eps + height (1 - ((x - centre)/width)^2)_+."""
    return EPS + height * np.maximum(1.0 - ((x - centre) / width) ** 2, 0.0)


def moment(x, b):
    vol = np.trapezoid(b, x)
    X = np.trapezoid(x * b, x) / vol
    return X, np.sqrt(np.trapezoid((x - X) ** 2 * b, x) / vol)


def test_cap_1d_against_fine_quadrature():
    x, diag = grid1d()
    h = cap(x, 0.1, 0.8, 0.4)
    out = diag(h[None])
    edge = 0.4 * np.sqrt(1 - (C - 1) * EPS / 0.8)  # h = c eps
    fine = np.linspace(0.1 - edge, 0.1 + edge, 200001)
    X, R = moment(fine, cap(fine, 0.1, 0.8, 0.4) - EPS)
    assert out["pieces"][0] == 1
    assert out["front"][0] == pytest.approx(edge, rel=1e-4)
    assert out["R"][0] == pytest.approx(R, rel=1e-3)
    assert out["X"][0] == pytest.approx(X, abs=1e-6)
    assert out["wall_gap"][0] == pytest.approx(1.0 - (0.1 + edge), abs=x[1] - x[0])
    assert out["mass"][0] == pytest.approx(np.trapezoid(h, x), rel=1e-12)
    assert out["H"][0] == pytest.approx(h.max())
    outside = h <= C * EPS  # the flat film and the cap's rim below the contour
    assert out["film_rms"][0] == pytest.approx(np.sqrt(np.mean((h[outside] - EPS) ** 2)),
                                               rel=0.02)  # the trapezoid's end weights


def test_film_spikes_stay_out_of_the_region_and_into_the_domain_moment():
    x, diag = grid1d()
    clean = cap(x, 0.0, 0.8, 0.3)
    spiky = clean.copy()
    spikes = [20, 60, 340, 380]  # single nodes, well above c eps, far from the blister
    spiky[spikes] = 0.08
    both = diag(np.stack([clean, spiky]))
    np.testing.assert_allclose(both["R"][1], both["R"][0], rtol=1e-12)
    np.testing.assert_allclose(both["front"][1], both["front"][0], rtol=1e-12)
    assert both["pieces"][1] == 1
    assert both["R_domain"][1] > 1.05 * both["R_domain"][0]  # the old measure sees the film
    assert both["R_domain"][1] == pytest.approx(moment(x, spiky - EPS)[1], rel=1e-12)
    outside = np.abs(x) > 0.3 * np.sqrt(1 - (C - 1) * EPS / 0.8) + 1e-9
    w = np.full(x.size, x[1] - x[0])
    w[[0, -1]] *= 0.5
    rms = np.sqrt(np.sum((w * (spiky - EPS) ** 2)[outside]) / w[outside].sum())
    assert both["film_rms"][1] == pytest.approx(rms, rel=1e-12)


def test_two_bumps_split_at_a_neck_are_one_region():
    x, diag = grid1d()
    two = np.maximum(cap(x, -0.3, 0.6, 0.25), cap(x, 0.3, 0.5, 0.25))  # neck at h = eps
    out = diag(two[None])
    assert out["pieces"][0] == 2
    edge = 0.25 * np.sqrt(1 - (C - 1) * EPS / 0.5)
    assert out["front"][0] == pytest.approx((0.3 + edge + 0.3 + 0.25 *
                                             np.sqrt(1 - (C - 1) * EPS / 0.6)) / 2, rel=1e-3)
    inside = two > C * EPS
    b = (two - EPS)[inside]
    X = np.sum(x[inside] * b) / b.sum()
    assert out["R"][0] == pytest.approx(np.sqrt(np.sum((x[inside] - X) ** 2 * b) / b.sum()),
                                        rel=1e-12)
    # the piece of the maximum alone, as a region without the fragment rule would take
    alone = Diagnostics((x.size,), (x[1] - x[0],), 1.0, False, EPS, C, 1.0)(two[None])
    assert alone["pieces"][0] == 1 and alone["R"][0] < 0.5 * out["R"][0]


def test_a_neck_dipping_below_the_contour_moves_r_and_the_front_only_a_little():
    x, diag = grid1d()
    base = cap(x, 0.0, 0.6, 0.5)
    neck = 1.0 - 0.9 * np.exp(-(x / 0.02) ** 2)  # a thin neck at x = 0
    above = EPS + (base - EPS) * neck
    above[np.abs(x) < 0.01] = np.maximum(above[np.abs(x) < 0.01], 1.05 * C * EPS)
    below = above.copy()
    below[np.abs(x) < 0.01] = 0.95 * C * EPS
    out = diag(np.stack([above, below]))
    assert list(out["pieces"]) == [1, 2]
    assert out["R"][1] == pytest.approx(out["R"][0], rel=2e-3)
    assert out["front"][1] == pytest.approx(out["front"][0], rel=1e-12)


def test_a_blister_at_the_wall():
    x, diag = grid1d(n=201)
    h = cap(x, 0.95, 0.8, 0.3)  # spills over the boundary at x = 1
    out = diag(h[None])
    assert out["wall_gap"][0] == 0.0
    edge = 0.95 - 0.3 * np.sqrt(1 - (C - 1) * EPS / 0.8)
    assert out["front"][0] == pytest.approx((1.0 - edge) / 2, rel=1e-3)
    # distance to the wall in the middle of the box: the last region node's
    out = diag(cap(x, 0.0, 0.8, 0.3)[None])
    inside = x[cap(x, 0.0, 0.8, 0.3) > C * EPS]
    assert out["wall_gap"][0] == pytest.approx(1.0 - inside.max())


def test_members_are_independent_and_an_empty_region_gives_nan():
    x, diag = grid1d(n=101)
    profiles = [cap(x, c, 0.7, 0.2) for c in (-0.5, 0.0, 0.4)] + [np.full(x.size, EPS)]
    batch = diag(np.stack(profiles))
    for k, h in enumerate(profiles):
        one = diag(h[None])
        for key, value in one.items():
            np.testing.assert_array_equal(batch[key][k], value[0], err_msg=key)
    assert np.isnan(batch["R"][3]) and batch["front"][3] == 0 and batch["pieces"][3] == 0


def test_periodic_bump_across_the_wrap():
    x, diag = grid1d(n=200, periodic=True)
    centred = cap(x, 0.0, 0.7, 0.3)
    wrapped = np.roll(centred, x.size // 2)  # the same bump, centred on x = +-1
    out = diag(np.stack([centred, wrapped]))
    assert list(out["pieces"]) == [1, 1]
    np.testing.assert_allclose(out["R"][1], out["R"][0], rtol=1e-12)
    np.testing.assert_allclose(out["front"][1], out["front"][0], rtol=1e-12)
    assert abs(abs(out["X"][1]) - 1.0) < 1e-9 and abs(out["X"][0]) < 1e-9
    assert np.isinf(out["wall_gap"]).all()


def test_excess_moment_sees_the_whole_cap_and_the_film_with_its_sign():
    x, diag = grid1d()
    w = np.full(x.size, x[1] - x[0])
    w[[0, -1]] *= 0.5
    h = cap(x, 0.1, 0.8, 0.4)
    # the whole cap, its rim below the contour included: X = 0.1, R^2 = width^2 / 5
    assert diag(h[None])["R_excess"][0] == pytest.approx(0.4 / np.sqrt(5), rel=1e-4)
    # a film perturbation with no volume and no first moment (two nodes raised, two nearer
    # ones lowered, symmetric about x = 0) moves R_excess^2 by its second moment / V
    i = [40, 360, 80, 320]
    p = np.zeros(x.size)
    p[i] = [0.005, 0.005, -0.005, -0.005]
    volume = np.sum(w * (h - EPS))
    centre = np.sum(w * x * (h - EPS)) / volume
    shift = np.sum(w * (x - centre) ** 2 * p) / volume
    both = diag(np.stack([h, h + p]))
    assert both["R_excess"][1] ** 2 - both["R_excess"][0] ** 2 == pytest.approx(shift,
                                                                              rel=1e-9)
    assert shift > 0  # the raised nodes lie farther out
    np.testing.assert_array_equal(both["R"][1], both["R"][0])  # no node crossed c eps
    # periodic: the same cap across the wrap
    xp, periodic = grid1d(n=200, periodic=True)
    centred = cap(xp, 0.0, 0.7, 0.3)
    out = periodic(np.stack([centred, np.roll(centred, 100)]))
    np.testing.assert_allclose(out["R_excess"][1], out["R_excess"][0], rtol=1e-12)
    assert out["R_excess"][0] == pytest.approx(0.3 / np.sqrt(5), rel=1e-3)


def grid2d(n=201, L=1.0):
    dx = 2 * L / (n - 1)
    x = -L + dx * np.arange(n)
    return x, Diagnostics((n, n), (dx, dx), L, False, EPS, C, 0.1)


def test_disc_2d_against_polar_quadrature():
    x, diag = grid2d()
    X, Y = np.meshgrid(x, x)  # numpy order (y, x)
    x0, y0, w, a = 0.2, -0.1, 0.4, 0.8
    h = EPS + a * np.maximum(1 - ((X - x0) ** 2 + (Y - y0) ** 2) / w ** 2, 0)
    out = diag(h[None])
    edge = w * np.sqrt(1 - (C - 1) * EPS / a)
    r = np.linspace(0, edge, 200001)
    b = a * (1 - r ** 2 / w ** 2)
    R = np.sqrt(np.trapezoid(r ** 3 * b, r) / np.trapezoid(r * b, r))
    assert out["front"][0] == pytest.approx(edge, rel=0.01)  # the area of its nodes
    assert out["R"][0] == pytest.approx(R, rel=0.005)
    assert out["R_excess"][0] == pytest.approx(w / np.sqrt(3), rel=1e-3)  # the whole cap
    np.testing.assert_allclose(out["X"][0], [x0, y0], atol=1e-6)
    assert out["wall_gap"][0] == pytest.approx(1.0 - (x0 + edge), abs=2 * (x[1] - x[0]))


def test_2d_pieces_touching_at_a_corner_are_apart():
    x, diag = grid2d(n=41)
    h = np.full((41, 41), EPS)
    h[10:20, 10:20] = 0.5  # a square, and a smaller one touching it only at a corner
    h[20:23, 20:23] = 0.2
    labels = diag.pieces(h[None])
    assert len(np.unique(labels)) == 3  # two pieces and the outside
    out = diag(h[None])
    assert out["pieces"][0] == 1  # the small one holds under a tenth of the volume
    assert out["front"][0] == pytest.approx(np.sqrt(100 * (x[1] - x[0]) ** 2 / np.pi))
