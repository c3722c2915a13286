import numpy as np

from body_tracker.pyramid import EDGE_KAPPA, RIDGE_KAPPA, Pyramid, sample


def test_four_levels_halving(rng):
    pyr = Pyramid((rng.random((486, 640, 3)) * 255).astype(np.uint8))
    assert len(pyr) == 4
    assert [lv.shape for lv in pyr.levels] == [(486, 640, 3), (243, 320, 3), (122, 160, 3), (61, 80, 3)]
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


def test_sample_is_bilinear():
    img = np.add.outer(np.arange(50.0) * 2.0, np.arange(60.0) * 0.5).astype(np.float32)  # 2y + 0.5x
    x = np.array([[3.25, 10.5], [40.0, 0.0]])
    y = np.array([[7.5, 0.25], [20.75, 49.0]])
    np.testing.assert_allclose(sample(img, x, y)[..., 0], 2 * y + 0.5 * x, atol=0.05)
    big = np.full(70000, 5.0)
    assert sample(img, big, big).shape == (70000, 1)  # beyond remap's 32767 limit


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
