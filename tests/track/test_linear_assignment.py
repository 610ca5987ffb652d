"""Gated and fused costs (eqs. 12-16), Hungarian matching with a threshold, and the cascade's age priority."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from app.config import AppearanceConfig, AssociationConfig
from app.track.association import Cascade
from app.track.kalman_filter import KalmanFilter
from app.track.linear_assignment import INFEASIBLE, fused_cost, matching_cascade, min_cost_matching


def test_gate_is_the_chi_square_095_quantile_for_4_dof():
    def gate(config: AssociationConfig) -> float:
        return Cascade(config, AppearanceConfig(), KalmanFilter()).mahalanobis_gate

    assert gate(AssociationConfig()) == pytest.approx(9.4877, abs=1e-4)
    assert gate(AssociationConfig(gating_chi2_quantile=0.99)) == pytest.approx(chi2.ppf(0.99, 4))


def test_motion_only_cost_is_the_mahalanobis_distance_over_its_gate():
    cost = fused_cost(np.array([[0.0, 4.0, 10.0]]), 8.0)
    np.testing.assert_allclose(cost, [[0.0, 0.5, INFEASIBLE]])


def test_fused_cost_of_eq_16_needs_both_gates():
    maha = np.array([[2.0, 2.0, 20.0]])
    cosine = np.array([[0.1, 0.5, 0.0]])
    cost = fused_cost(maha, 8.0, cosine, cosine_gate=0.2, z=0.25)
    assert cost[0, 0] == pytest.approx(0.25 * 2 / 8 + 0.75 * 0.1 / 0.2)
    assert cost[0, 1] == INFEASIBLE  # appearance too far (eq. 14)
    assert cost[0, 2] == INFEASIBLE  # motion outside the gate (eq. 12)


def test_min_cost_matching_is_optimal_and_rejects_pairs_above_the_threshold():
    cost = np.array([[0.1, 0.2, 0.9], [0.15, 0.9, 0.9], [0.9, 0.9, 0.9]])
    matches, rows, cols = min_cost_matching(cost, max_cost=0.5)
    assert sorted(map(tuple, matches.tolist())) == [(0, 1), (1, 0)]  # total 0.35 beats greedy (0,0)+nothing
    assert rows.tolist() == [2] and cols.tolist() == [2]


def test_infeasible_entries_do_not_distort_the_assignment():
    # without clipping, avoiding the huge entry would force the 0.4 + 0.4 solution over 0.0 + infeasible
    cost = np.array([[0.0, 0.4], [0.4, INFEASIBLE]])
    matches, rows, cols = min_cost_matching(cost, max_cost=0.5)
    assert len(matches) in (1, 2)
    assert (cost[matches[:, 0], matches[:, 1]] <= 0.5).all()


def test_empty_problems():
    matches, rows, cols = min_cost_matching(np.zeros((0, 3)), 0.5)
    assert matches.shape == (0, 2) and rows.size == 0 and cols.tolist() == [0, 1, 2]
    matches, rows, cols = matching_cascade(np.zeros((2, 0)), np.array([1, 2]), 1.0)
    assert matches.shape == (0, 2) and rows.tolist() == [0, 1] and cols.size == 0


def test_cascade_gives_the_recently_seen_track_priority_over_a_cheaper_older_one():
    cost = np.array([[0.8], [0.1]])  # track 0 seen last frame, track 1 lost 3 frames with a cheaper cost
    age = np.array([1, 3])
    matches, rows, cols = matching_cascade(cost, age, max_cost=1.0)
    assert matches.tolist() == [[0, 0]] and rows.tolist() == [1] and cols.size == 0
    plain, _, _ = min_cost_matching(cost, 1.0)
    assert plain.tolist() == [[1, 0]]  # one global Hungarian would have chosen the old track


def test_cascade_lets_older_tracks_take_what_recent_ones_leave():
    cost = np.array([[0.2, 0.9, 2.0], [0.3, 0.1, 2.0], [2.0, 2.0, 0.5]])
    matches, rows, cols = matching_cascade(cost, np.array([1, 2, 5]), max_cost=1.0)
    assert matches.tolist() == [[0, 0], [1, 1], [2, 2]]
    assert rows.size == 0 and cols.size == 0
