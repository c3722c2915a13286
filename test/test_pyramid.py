# SPDX-License-Identifier: BSD-3-Clause
import numpy as np
import pytest

from body_tracker.pyramid import EDGE_KAPPA, RIDGE_KAPPA, Pyramid, level_window, upsample


def test_four_levels_halving(rng):
    pyr = Pyramid((rng.random((486, 640, 3)) * 255).astype(np.uint8))
    assert len(pyr) == 4
    assert [lv.shape for lv in pyr.levels] == [
        (486, 640, 3),
        (243, 320, 3),
        (122, 160, 3),
        (61, 80, 3),
    ]
    assert all(lv.dtype == np.float32 for lv in pyr.levels)
    # each level is smoother than the one below
    assert np.std(pyr.levels[3]) < np.std(pyr.levels[1]) < np.std(pyr.levels[0])


def test_level_coordinates_follow_pyrdown():
    img = np.zeros((200, 200), np.uint8)
    img[100, 60] = 255  # a dot at (x=60, y=100)
    pyr = Pyramid(img)
    for level in range(4):
        lv = pyr.levels[level][..., 0]
        y, x = np.unravel_index(np.argmax(lv), lv.shape)
        ex, ey = pyr.level_coords(60.0, 100.0, level)
        assert abs(x - ex) <= 0.5 and abs(y - ey) <= 0.5


@pytest.mark.parametrize("level", [1, 2, 3])
def test_upsample_reads_each_level_bilinearly_at_p_over_2_to_the_level(level):
    rng = np.random.default_rng(level)
    img = rng.random((61, 83, 3)).astype(np.float32)
    box = (
        37,
        21,
        min(190, (83 << level) - 1),
        min(170, (61 << level) - 1),
    )  # level-0 pixels, inclusive
    x0, y0, x1, y1 = level_window((61 << level, 83 << level), level, box)
    up = upsample(img[y0:y1, x0:x1], (x0, y0), level, box)
    ys, xs = np.mgrid[box[1] : box[3] + 1, box[0] : box[2] + 1]
    fx, fy = xs / 2**level, ys / 2**level
    i, j = np.floor(fx).astype(int), np.floor(fy).astype(int)
    i1, j1 = np.minimum(i + 1, 82), np.minimum(j + 1, 60)
    a, b = (fx - i)[..., None], (fy - j)[..., None]
    expected = (
        (1 - a) * (1 - b) * img[j, i]
        + a * (1 - b) * img[j, i1]
        + (1 - a) * b * img[j1, i]
        + a * b * img[j1, i1]
    )
    np.testing.assert_allclose(up, expected, atol=1e-6)


def test_derivatives_of_a_ramp_and_their_bounds():
    ramp = np.tile(np.linspace(0, 1, 101, dtype=np.float32), (80, 1))  # I = x / 100
    pyr = Pyramid(np.dstack([ramp] * 3))
    g = pyr.gradients[0]
    np.testing.assert_allclose(g[40, 20:80, 0], 0.01, rtol=1e-3)  # Ix of channel 0
    np.testing.assert_allclose(g[40, 20:80, 3], 0.0, atol=1e-6)  # Iy
    step = np.zeros((40, 40), np.float32)
    step[:, 20:] = 1.0
    assert np.abs(Pyramid(step).gradients[0]).max() <= EDGE_KAPPA / 2 + 1e-6
    checker = (np.indices((40, 40)).sum(0) % 2).astype(np.float32)
    assert np.abs(Pyramid(checker).hessians[0]).max() <= RIDGE_KAPPA
