"""Temporal estimators (``estimation.temporal``) against a dense GP over (x, y, t) with the same
space-time product kernel, solved directly with numpy; their configuration; and a mission that
uses them, rolled back and replayed."""

from __future__ import annotations

import numpy as np
import pytest

import swarmcov
from swarmcov.errors import ConfigError
from swarmcov.estimation.base import evaluate_kernel
from swarmcov.estimation.temporal import (
    TemporalCellGaussianProcess,
    TemporalGridGaussianProcess,
    TimeModel,
)
from swarmcov.world import World

NOISE = 0.01


def _dense(kind, scale, model, x, t, y, grid, t_read):
    """The dense GP's posterior on ``grid`` at ``t_read``: ``K = K_s * K_t + s^2 I``."""
    k = evaluate_kernel(kind, scale, x, x) * model.kernel(t, t) + NOISE * np.eye(len(x))
    ks = evaluate_kernel(kind, scale, x, grid) * model.kernel(t, np.array([t_read]))
    alpha = np.linalg.solve(k, y)
    mean = ks.T @ alpha
    prior = model.kernel(np.array([t_read]), np.array([t_read]))[0, 0]
    var = prior - np.einsum("ij,ij->j", ks, np.linalg.solve(k, ks))
    return mean, var


def _data(grid, rng):
    """Batches of measurements at grid points: (points, values, times) and the read times."""
    batches = []
    for t0 in (0.0, 1.5, 4.0, 6.5):
        m = 6
        idx = rng.integers(0, len(grid), m)
        times = t0 + np.sort(rng.choice([0.0, 0.0, 0.3, 0.7], m))  # several times in a batch
        batches.append((grid[idx], rng.normal(1.0, 0.5, m), times))
    return batches


MODELS = [TimeModel("forgetting", process_noise=0.2), TimeModel("ou", time_scale=1.7)]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.kind)
@pytest.mark.parametrize("kind", ["gaussian", "exponential"])
@pytest.mark.parametrize("cls", [TemporalCellGaussianProcess, TemporalGridGaussianProcess])
def test_temporal_estimators_equal_the_dense_space_time_gp(cls, kind, model) -> None:
    grid = World(domain=(0.0, 1.0, 0.0, 0.8), spacing=0.1).centres
    scale = 0.04 if kind == "gaussian" else 0.3
    est = cls(kind, scale, NOISE, model=model)
    est.attach_grid(grid)
    rng = np.random.default_rng(5)
    xs, ts, ys = [], [], []
    for points, values, times in _data(grid, rng):
        est.add(points, values, times)
        xs.append(points)
        ts.append(times)
        ys.append(values)
        t_read = float(times.max()) + 0.4  # a read after the batch, predicted forward
        mean, var = est.grid_mean_variance(t_read)
        x, t, y = np.concatenate(xs), np.concatenate(ts), np.concatenate(ys)
        dm, dv = _dense(kind, scale, model, x, t, y, grid, t_read)
        assert np.allclose(mean, dm, rtol=1e-8, atol=1e-8)
        assert np.allclose(var, dv, rtol=1e-8, atol=1e-8)
    # a measurement before the posterior's time is refused: the filter runs forward
    with pytest.raises(ValueError, match=r"^times: must not precede"):
        est.add(grid[:1], np.ones(1), np.zeros(1))


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.kind)
def test_reads_do_not_change_the_posterior(model) -> None:
    grid = World(domain=(0.0, 1.0, 0.0, 0.8), spacing=0.1).centres
    a = TemporalCellGaussianProcess("gaussian", 0.04, NOISE, model=model)
    b = TemporalCellGaussianProcess("gaussian", 0.04, NOISE, model=model)
    a.attach_grid(grid)
    b.attach_grid(grid)
    for points, values, times in _data(grid, np.random.default_rng(2)):
        a.add(points, values, times)
        a.grid_mean_variance(float(times.max()) + 0.1)  # reads in between for a only
        b.add(points, values, times)
    ma, va = a.grid_mean_variance(9.0)
    mb, vb = b.grid_mean_variance(9.0)
    assert np.allclose(ma, mb, rtol=1e-10, atol=1e-12)
    assert np.allclose(va, vb, rtol=1e-10, atol=1e-12)


def test_an_estimate_forgets_what_it_has_not_seen_again() -> None:
    grid = World(domain=(0.0, 1.0, 0.0, 1.0), spacing=0.1).centres
    for model in MODELS:
        est = TemporalGridGaussianProcess("gaussian", 0.04, NOISE, model=model)
        est.attach_grid(grid)
        est.add(grid[:10], np.ones(10), 0.0)
        _, v0 = est.grid_mean_variance(0.0)
        _, v1 = est.grid_mean_variance(30.0)
        assert np.all(v1[:10] > v0[:10] + 0.5)  # 30 s later, little is known there


@pytest.mark.parametrize(
    "keys, message",
    [
        ({"estimation.temporal": "forgetting"}, r"^estimation\.process_noise: required"),
        ({"estimation.temporal": "ou"}, r"^estimation\.time_scale: required"),
        (
            {"estimation.temporal": "ou", "estimation.time_scale": 5, "estimation.method": "exact"},
            r"^estimation\.temporal: 'ou' works with estimation\.method 'cells' or 'grid'",
        ),
        ({"estimation.process_noise": 0.1}, r"^estimation\.process_noise: given with temporal"),
        ({"estimation.temporal": "sometimes"}, r"^estimation\.temporal: must be one of"),
        (
            {"estimation.temporal": "forgetting", "estimation.process_noise": -1},
            r"^estimation\.process_noise: must be a finite number > 0",
        ),
    ],
)
def test_bad_temporal_keys_are_refused(keys, message) -> None:
    base = {"estimation.method": "cells"}
    with pytest.raises(ConfigError, match=message):
        swarmcov.load_scenario("scenario1").replace_keys({**base, **keys})


def _mission_config(method: str, temporal: dict):
    keys = {
        "field.kind": "drifting",
        "field.bumps": [],
        "field.features": [[0.3, 0.3, 0.1, 1.0, 0.05, 0.02], [0.7, 0.6, 0.08, 0.5, -0.03, 0.04]],
        "mission.iterations": 3,
        "navigation.timeout": 1.0,
        "sensing.every_steps": 5,
        "estimation.method": method,
        **temporal,
    }
    return swarmcov.load_scenario("scenario1").replace_keys(keys)


@pytest.mark.parametrize("method", ["cells", "grid"])
def test_a_temporal_mission_is_all_or_nothing(method: str) -> None:
    config = _mission_config(method, {"estimation.temporal": "ou", "estimation.time_scale": 5.0})
    a = swarmcov.Mission(config, seed=4)
    assert a.estimator.temporal
    rows_a = list(a)
    b = swarmcov.Mission(config, seed=4)
    b.step()
    original = b.partition.split
    calls = []

    def broken(*args, **kwargs):
        calls.append(1)
        raise KeyboardInterrupt

    b.partition.split = broken  # the step reaches the estimator, then fails
    with pytest.raises(KeyboardInterrupt):
        b.step()
    assert calls
    b.partition.split = original
    rows_b = [rows_a[0], *list(b)]
    for ra, rb in zip(rows_a, rows_b, strict=True):
        assert {k: v for k, v in ra.items() if not k.startswith("t_")} == {
            k: v for k, v in rb.items() if not k.startswith("t_")
        }
    assert np.array_equal(a.state.mean, b.state.mean)
