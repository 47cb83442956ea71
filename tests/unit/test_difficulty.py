"""RBF network, TOPSIS and the difficulty controller (Eq 20-26)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pymcdm.methods import TOPSIS
from pymcdm.normalizations import vector_normalization
from sklearn.base import clone
from sklearn.utils.estimator_checks import check_estimator

from rehabarm.adapt.difficulty import ControllerSettings, DifficultyController
from rehabarm.adapt.rbf import RBFNetwork
from rehabarm.adapt.topsis import topsis
from rehabarm.assess.desired import PAPER_DURATIONS_S, desired_indicators
from rehabarm.errors import ConfigError, InputError

L = 0.22672


# --- RBFNetwork -------------------------------------------------------------------------------


def test_fits_a_smooth_1d_function() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 0.12, (300, 1))
    f = lambda k: 0.2 * np.sin(40 * k) + 3 * k  # noqa: E731
    net = RBFNetwork(alpha=1e-6).fit(x, f(x[:, 0]))
    test = np.linspace(0, 0.12, 500)[:, None]
    rmse = np.sqrt(np.mean((net.predict(test) - f(test[:, 0])) ** 2))
    assert rmse < 0.005  # 1.5 % of the function's range


def test_fits_a_smooth_3d_function() -> None:
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (2000, 3))

    def f(p: np.ndarray) -> np.ndarray:
        return np.exp(-np.sum(p**2, axis=1)) + 0.3 * p[:, 0]

    test = rng.uniform(-0.9, 0.9, (1000, 3))

    def rmse(net: RBFNetwork) -> float:
        return float(np.sqrt(np.mean((net.predict(test) - f(test)) ** 2)))

    # Haykin's width shrinks as nodes are added, and in 3-D the Gaussians then barely overlap:
    # 40 nodes fit to 4 % of the function's range (1.6); a wider given width does better
    assert rmse(RBFNetwork(n_nodes=40, alpha=1e-8).fit(x, f(x))) < 0.07
    assert rmse(RBFNetwork(n_nodes=80, width=0.6, alpha=1e-8).fit(x, f(x))) < 0.01


def test_matches_a_direct_numpy_network() -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, (200, 2))
    y = np.cos(3 * x[:, 0]) * x[:, 1]
    net = RBFNetwork(n_nodes=8, width=0.3).fit(x, y)
    # the same network built by hand from the learned centres (well conditioned: sigma 0.3)
    phi = np.exp(-np.sum((x[:, None, :] - net.centers_[None]) ** 2, axis=2) / (2 * 0.3**2))
    w, *_ = np.linalg.lstsq(phi, y, rcond=None)
    np.testing.assert_allclose(net.weights_, w, atol=1e-9)
    np.testing.assert_allclose(net.predict(x), phi @ w, atol=1e-9)
    assert net.condition_ < 1e6


def test_haykin_width_and_conditioning() -> None:
    x = np.linspace(0, 0.12, 200)[:, None]
    y = np.sin(40 * x[:, 0])
    plain = RBFNetwork().fit(x, y)
    mu_max = np.max(np.abs(plain.centers_[:, None, 0] - plain.centers_[None, :, 0]))
    assert plain.width_ == pytest.approx(mu_max / np.sqrt(40))  # Eq 24
    assert plain.condition_ > 1e10  # the paper's width on one input: ill-conditioned
    ridge = RBFNetwork(alpha=1e-6).fit(x, y)
    assert np.abs(ridge.weights_).max() < 10 < np.abs(plain.weights_).max()
    assert np.sqrt(np.mean((ridge.predict(x) - y) ** 2)) < 0.005


def test_fewer_distinct_samples_than_nodes() -> None:
    x = np.array([[0.01], [0.05], [0.05], [0.09]])
    net = RBFNetwork(n_nodes=20).fit(x, [1.0, 2.0, 2.0, 0.5])
    assert net.n_nodes_ == 3
    np.testing.assert_allclose(net.predict([[0.01], [0.05], [0.09]]), [1.0, 2.0, 0.5], atol=1e-6)
    single = RBFNetwork().fit([[0.1], [0.1]], [3.0, 3.0])
    assert single.n_nodes_ == 1
    assert single.predict([[0.1]]) == pytest.approx([3.0])


def test_scikit_learn_estimator_contract() -> None:
    net = RBFNetwork(n_nodes=5, alpha=1e-3)
    assert clone(net).get_params() == net.get_params()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # check_estimator warns about the skipped check below
        results = check_estimator(RBFNetwork(), on_fail=None)
    failed = {r["check_name"] for r in results if r["status"] == "failed"}
    skipped = {r["check_name"] for r in results if r["status"] == "skipped"}
    assert failed == set()
    # array-API input is checked only when SCIPY_ARRAY_API is set: nothing of ours to skip
    assert skipped <= {"check_array_api_input"}
    assert len(results) > 40


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"n_nodes": 0}, "n_nodes"), ({"alpha": -1.0}, "alpha"), ({"width": 0.0}, "width")],
)
def test_bad_rbf_settings(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RBFNetwork(**kwargs).fit([[0.0], [1.0]], [0.0, 1.0])


# --- TOPSIS -----------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    st.integers(2, 12).flatmap(
        lambda n: st.integers(1, 6).flatmap(
            lambda c: st.tuples(
                arrays(float, (n, c), elements=st.floats(0.1, 100.0)),
                arrays(float, c, elements=st.floats(0.01, 1.0)),
                arrays(bool, c),
            )
        )
    )
)
def test_topsis_equals_pymcdm_with_vector_normalisation(case: tuple) -> None:
    matrix, weights, benefit = case
    if np.all(np.ptp(matrix, axis=0) == 0):
        return  # all alternatives equal: pymcdm divides 0 by 0 (ours: closeness 1, tested below)
    ours = topsis(matrix, weights, benefit)
    types = np.where(benefit, 1, -1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # pymcdm's note on dominant alternatives
        peer = TOPSIS(normalization_function=vector_normalization)(
            matrix, weights / weights.sum(), types
        )
    np.testing.assert_allclose(ours, peer, atol=1e-12)


def test_topsis_ranks_and_degenerate_columns() -> None:
    c = topsis([[1, 1], [2, 2], [3, 3]], [1, 1], [False, False])
    assert np.argmax(c) == 0
    assert c[0] == pytest.approx(1.0)
    assert c[2] == pytest.approx(0.0)
    same = topsis([[0, 1], [0, 2]], [1, 1], [False, False])  # a zero column counts for nothing
    assert same[0] > same[1]
    assert topsis([[1, 1], [1, 1]], [1, 1], [True, True]).tolist() == [1.0, 1.0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (([[1, 2]], [0, 0], [True, True]), "sum > 0"),
        (([[1, 2]], [1, -1], [True, True]), ">= 0"),
        (([[1, 2]], [np.nan, 1], [True, True]), "weights"),
        (([[1, np.nan]], [1, 1], [True, True]), "finite"),
        (([[1, 2]], [1], [True, True]), "2 values each"),
    ],
)
def test_topsis_bad_input(args: tuple, message: str) -> None:
    with pytest.raises(InputError, match=message):
        topsis(*args)


# --- the controller ---------------------------------------------------------------------------


def synthetic_subject(k: float, duration: float, rng: np.random.Generator) -> np.ndarray:
    """Errors [dP, dS, dD] of a subject on a velocity admittance (an independent model).

    The hand's force falls with speed (force-velocity: F = F0 (1 - v / v_max), F0 = 8 N,
    v_max = 0.5 m/s), the handle moves at v = k F, the reach keeps its minimum-jerk shape, and
    smoothness suffers as the speed strays from the intended one; plus noise.
    """
    f0, v_max = 8.0, 0.5
    p = k * f0 / (1 + k * f0 / v_max)
    p_d = 1.875 * L / duration
    s = 8 / 15 - 0.5 * np.log(max(p, 1e-4) / p_d) ** 2
    d = 1.875 * L / max(p, 1e-4)
    noise = rng.normal(0, 1, 3) * [0.005, 0.01, 0.05]
    return np.array([p_d - p, 8 / 15 - s, duration - d]) + noise


def run_task(duration: float, seed: int, rounds: int = 10) -> DifficultyController:
    rng = np.random.default_rng(seed)
    controller = DifficultyController(desired_indicators(L, duration_s=duration).peak_speed_m_s)
    for _ in range(rounds):
        k = controller.k_
        controller.update(k, synthetic_subject(k, duration, rng))
    return controller


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_errors_inside_x_star_within_ten_rounds_and_faster_tasks_get_larger_k(seed: int) -> None:
    x_star = np.array(ControllerSettings().desired_min_error)
    finals = []
    for duration in PAPER_DURATIONS_S:
        c = run_task(duration, seed)
        assert c.decisions_[0].k_used == 0.1  # cold start at k0
        clean = np.abs(synthetic_subject(c.k_, duration, _NoNoise()))
        assert (clean < x_star).all(), (duration, c.k_, clean)
        finals.append(c.k_)
    assert finals == sorted(finals)  # slower tasks, smaller k (Tables 1-2)
    assert finals[0] < 0.03 < 0.06 < finals[-1]


class _NoNoise(np.random.Generator):
    def __init__(self) -> None:
        super().__init__(np.random.PCG64(0))

    def normal(self, *args: object, **kwargs: object) -> np.ndarray:  # type: ignore[override]
        return np.zeros(3)


def test_k_moves_at_most_max_step_and_stays_in_range() -> None:
    c = run_task(4.5, seed=5, rounds=15)
    ks = [d.k_used for d in c.decisions_] + [c.k_]
    assert np.max(np.abs(np.diff(ks))) <= 0.02 + 1e-12
    assert all(0.0 <= k <= 0.12 for k in ks)


def test_decisions_are_explained() -> None:
    c = run_task(2.5, seed=3)
    modes = [d.mode for d in c.decisions_]
    assert modes[0] == "explore"
    assert "topsis" in modes
    d = next(d for d in c.decisions_ if d.mode == "topsis")
    assert d.candidates is not None
    assert d.predicted is not None
    assert d.closeness is not None
    assert d.feasible is not None
    assert d.candidates.shape == (121,)
    assert d.predicted.shape == (121, 3)
    assert d.closeness.max() <= 1.0
    assert "TOPSIS: candidate" in d.reason
    assert d.k_next == pytest.approx(c.decisions_[c.decisions_.index(d) + 1].k_used)


def test_pretraining_makes_the_first_decision_informed() -> None:
    rng = np.random.default_rng(11)
    ks = rng.uniform(0.0, 0.12, 1200)
    errors = np.array([synthetic_subject(k, 1.5, rng) for k in ks])
    c = DifficultyController(desired_indicators(L, duration_s=1.5).peak_speed_m_s)
    c.pretrain(ks, errors)
    assert c.pretrained_ == 1200
    first = c.update(0.1, synthetic_subject(0.1, 1.5, rng))
    assert first.mode == "topsis"
    assert first.k_next < 0.1  # 0.1 is too fast for this subject: move down at once


def test_a_pretrained_controller_starts_where_its_networks_choose() -> None:
    # the paper's networks "skip the convergence procedure": the first round already runs at
    # the least assistance that meets x*, here found on the noise-free synthetic subject
    duration = 2.5
    rng = np.random.default_rng(12)
    ks = np.sort(rng.uniform(0.005, 0.12, 600))
    errors = np.array([synthetic_subject(k, duration, _NoNoise()) for k in ks])
    settings = ControllerSettings(tie_break="least_assistance")
    p_d = desired_indicators(L, duration_s=duration).peak_speed_m_s
    fine = np.linspace(0.0, 0.12, 12_001)
    x_star = np.array(settings.desired_min_error)
    meets = [np.all(np.abs(synthetic_subject(k, duration, _NoNoise())) <= x_star) for k in fine]
    least = fine[np.argmax(meets)]
    c = DifficultyController(p_d, settings).pretrain(ks, errors)
    assert c.start_ is not None
    assert c.start_.mode == "pretrained"
    assert c.start_.errors is None
    assert c.start_.to_dict()["errors"] is None
    assert c.k_ == c.start_.k_next == pytest.approx(least, abs=0.002), least
    assert abs(c.k_ - settings.k0) > settings.max_step  # not limited: no round ran before it
    # the cold start stays where it was asked for, or where there is too little to go on
    assert DifficultyController(p_d, settings.model_copy(update={"start": "k0"})).pretrain(
        ks, errors
    ).k_ == pytest.approx(0.1)
    few = DifficultyController(p_d, settings).pretrain(ks[:3], errors[:3])
    assert few.start_ is None
    assert few.k_ == pytest.approx(0.1)


def test_bad_rounds_are_refused_and_do_not_corrupt_the_model() -> None:
    c = run_task(3.5, seed=4, rounds=5)
    before = (list(c.history_k_), list(c.history_errors_), len(c.decisions_), c.k_)
    for k, errors, message in [
        (c.k_, [np.nan, 0.1, 0.1], "not all finite"),
        (c.k_, [np.inf, 0.1, 0.1], "not all finite"),
        (c.k_, [], "expected the 3 errors"),
        (0.5, [0.0, 0.0, 0.0], "within"),
        (np.nan, [0.0, 0.0, 0.0], "k = nan"),
    ]:
        with pytest.raises(InputError, match=message):
            c.update(k, errors)
    assert (list(c.history_k_), list(c.history_errors_), len(c.decisions_), c.k_) == before
    with pytest.raises(InputError, match="pretrain row 1"):
        c.pretrain([0.05, 0.2], [[0, 0, 0], [0, 0, 0]])
    assert len(c.history_k_) == len(before[0])


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"k_range": [0.0, 0.12], "k0": 0.2}, "k0 = 0.2: expected within k_range"),
        ({"k_range": [0.1, 0.05]}, "min 0.1 > max 0.05"),
        ({"weights": [0.0, 0.0, 0.0]}, "sum > 0"),
        ({"weights": [1.0, -1.0, 1.0]}, ">= 0"),
        ({"max_step": 0.0}, "max_step"),
    ],
)
def test_bad_controller_settings(data: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        ControllerSettings.from_mapping(data)


def test_decision_records_are_json() -> None:
    import json

    c = run_task(1.5, seed=8)
    records = [d.to_dict() for d in c.decisions_]
    text = json.dumps(records)
    back = json.loads(text)
    assert back[-1]["k_next"] == pytest.approx(c.k_)
    assert set(back[-1]["errors"]) == {"peak_speed_m_s", "smoothness", "duration_s"}
    assert any(r["closeness"] is not None and len(r["closeness"]) == 121 for r in back)
