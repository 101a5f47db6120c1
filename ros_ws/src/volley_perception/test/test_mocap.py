"""Mocap emulator: noise, dropouts, ghosts, occlusion, rigid fit (issue #5)."""

import math

import numpy as np
import pytest

from volley_perception.mocap import (
    DEFAULT_MARKERS,
    Dropout,
    MocapConfig,
    MocapEmulator,
    MocapFrame,
    Occluder,
    fit_rigid_body,
    kabsch_2d,
    rot,
    wrap_angle,
)

CLEAN = dict(dropout_probability=0.0, burst_probability=0.0, outlier_probability=0.0, ghost_rate=0.0)


def poses(rng, n):
    return zip(rng.uniform(-1.1, 1.1, n), rng.uniform(0.05, 1.55, n), rng.uniform(-math.pi, math.pi, n))


def test_kabsch_recovers_an_exact_transform():
    m = np.array(DEFAULT_MARKERS)
    obs = m @ rot(2.5).T + (0.3, -0.2)
    angle, t, res = kabsch_2d(m, obs)
    assert angle == pytest.approx(2.5) and t == pytest.approx([0.3, -0.2]) and res < 1e-12


def test_pose_noise_matches_the_marker_noise():
    emu = MocapEmulator(MocapConfig(seed=1, **CLEAN))
    rng = np.random.default_rng(0)
    ex, ey, eyaw = [], [], []
    for x, y, yaw in poses(rng, 2000):
        f = emu.capture(0, x, y, yaw)
        assert isinstance(f, MocapFrame) and f.n_markers == 4
        ex.append(f.x - x), ey.append(f.y - y), eyaw.append(wrap_angle(f.yaw - yaw))
    # 4 markers, sigma 0.5 mm: the centroid has 0.25 mm per axis
    assert np.std(ex) == pytest.approx(0.00025, rel=0.15) and np.std(ey) == pytest.approx(0.00025, rel=0.15)
    assert abs(np.mean(ex)) < 3e-5
    assert np.std(eyaw) < 0.02


def test_defaults_drop_some_frames_and_survive_ghosts_and_outliers():
    emu = MocapEmulator(MocapConfig(seed=5))
    rng = np.random.default_rng(1)
    errs = []
    for k, (x, y, yaw) in enumerate(poses(rng, 5000)):
        f = emu.capture(k * 4_000_000, x, y, yaw)
        if isinstance(f, MocapFrame):
            assert f.n_markers >= 3 and f.capture_time_ns == k * 4_000_000
            errs.append(math.hypot(f.x - x, f.y - y))
        else:
            assert isinstance(f, Dropout) and f.cause in ("burst", "dropout", "fit")
    c = emu.counters
    assert c["captured"] == 5000 and c["published"] == len(errs)
    assert 0.95 < c["published"] / 5000 < 0.995
    assert c["dropped/burst"] > 0 and c["ghost_markers"] > 0 and c["outlier_markers"] > 0
    errs = np.array(errs)
    assert np.median(errs) < 0.0005
    assert np.mean(errs > 0.003) < 0.002  # wrong fits are rare (the estimator's gate takes them)


def test_seeded_runs_repeat():
    a, b = MocapEmulator(MocapConfig(seed=9)), MocapEmulator(MocapConfig(seed=9))
    for k in range(200):
        assert a.capture(k, 0.1, 0.5, 0.3) == b.capture(k, 0.1, 0.5, 0.3)


def test_ghosts_do_not_confuse_the_fit():
    emu = MocapEmulator(
        MocapConfig(seed=2, dropout_probability=0, burst_probability=0, outlier_probability=0, ghost_rate=3.0)
    )
    rng = np.random.default_rng(4)
    for x, y, yaw in poses(rng, 300):
        f = emu.capture(0, x, y, yaw)
        if isinstance(f, MocapFrame):
            assert math.hypot(f.x - x, f.y - y) < 0.002 and abs(wrap_angle(f.yaw - yaw)) < 0.1


def test_a_paddle_over_the_puck_occludes_it():
    emu = MocapEmulator(MocapConfig(seed=3, **CLEAN))
    covering = Occluder(0.5, 0.5, 0.3, 0.08, 0.008, margin=0.03)
    assert emu.capture(0, 0.5, 0.5, 0.0, [covering]) == Dropout(0, "occlusion", 0)
    # a paddle touching the puck's side hides the markers on that side only
    side = Occluder(0.5, 0.5 + 0.035 + 0.008, 0.0, 0.08, 0.008, margin=0.02)
    f = emu.capture(1, 0.5, 0.5, 0.0, [side])
    hidden = side.covers(np.array(DEFAULT_MARKERS) + (0.5, 0.5)).sum()
    assert 0 < hidden < 2 and isinstance(f, MocapFrame) and f.n_markers == 4 - hidden
    far = Occluder(-0.5, 0.5, 0.0, 0.08, 0.008, margin=0.03)
    assert emu.capture(2, 0.5, 0.5, 0.0, [far]).n_markers == 4
    assert emu.counters["dropped/occlusion"] == 1


def test_fewer_than_min_markers_publish_nothing():
    emu = MocapEmulator(MocapConfig(seed=0, **{**CLEAN, "dropout_probability": 0.6}))
    for k in range(300):
        f = emu.capture(k, 0.0, 0.8, 1.0)
        if isinstance(f, MocapFrame):
            assert f.n_markers >= 3
    assert emu.counters["dropped/dropout"] > 50


def test_fit_without_a_consistent_pair_is_none():
    m = np.array(DEFAULT_MARKERS)
    assert fit_rigid_body(m, np.array([[0.0, 0.0]]), 0.0025, 0.005) is None
    assert fit_rigid_body(m, np.array([[0.0, 0.0], [0.2, 0.0]]), 0.0025, 0.005) is None


@pytest.mark.parametrize(
    "bad",
    [
        dict(min_markers=2),
        dict(min_markers=5),
        dict(noise_sigma=-1.0),
        dict(dropout_probability=1.5),
        dict(markers=((0, 0), (1, 1))),
    ],
)
def test_bad_config_raises(bad):
    with pytest.raises(ValueError):
        MocapEmulator(MocapConfig(**bad))
