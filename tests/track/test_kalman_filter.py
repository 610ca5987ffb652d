"""Kalman filter math: convergence on constant-velocity boxes, covariance health, noise scaling, gating."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.errors import ConfigError
from app.track.kalman_filter import KalmanFilter, measurement_to_xyxy, xyxy_to_measurement


def moving_box(frame: int) -> np.ndarray:
    """(1, 4) xyxy of a box moving (+3, -2) px/frame and growing 0.5 px wide, 0.25 px high per frame."""
    w, h = 60 + 0.5 * frame, 30 + 0.25 * frame
    u, v = 100 + 3.0 * frame, 400 - 2.0 * frame
    return np.array([[u - w / 2, v - h / 2, u + w / 2, v + h / 2]])


@pytest.mark.parametrize("kf_state", ["xywh", "xyah"])
def test_constant_velocity_box_prediction_error_goes_to_zero(kf_state):
    kf = KalmanFilter(kf_state)
    mean, cov = kf.initiate(xyxy_to_measurement(moving_box(0), kf_state))
    errors = []
    for frame in range(1, 80):
        mean, cov = kf.predict(mean, cov)
        truth = moving_box(frame)
        errors.append(np.abs(measurement_to_xyxy(mean, kf_state) - truth).max())
        mean, cov = kf.update(mean, cov, xyxy_to_measurement(truth, kf_state))
    assert errors[0] > 2.0  # starts at zero velocity, so the first prediction is off by the motion
    assert errors[-1] < 0.05
    assert max(errors[-10:]) < 0.1
    assert mean[0, 4] == pytest.approx(3.0, abs=0.01) and mean[0, 5] == pytest.approx(-2.0, abs=0.01)
    if kf_state == "xywh":
        assert mean[0, 6] == pytest.approx(0.5, abs=0.01)  # the width velocity itself is estimated (eq. 10)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0, 1000), st.floats(0, 600), st.floats(2, 300), st.floats(2, 300)), min_size=1, max_size=6
    ),
    st.sampled_from(["xywh", "xyah"]),
)
def test_covariance_stays_symmetric_positive_definite(boxes, kf_state):
    kf = KalmanFilter(kf_state)
    xyxy = np.array([[x, y, x + w, y + h] for x, y, w, h in boxes])
    rng = np.random.default_rng(0)
    mean, cov = kf.initiate(xyxy_to_measurement(xyxy, kf_state))
    for step in range(30):
        mean, cov = kf.predict(mean, cov)
        if step % 3 != 2:  # some frames without a measurement
            noisy = xyxy + rng.normal(0, 1.0, xyxy.shape)
            mean, cov = kf.update(mean, cov, xyxy_to_measurement(noisy, kf_state))
        np.testing.assert_allclose(cov, cov.transpose(0, 2, 1), atol=1e-9)
        assert (np.linalg.eigvalsh(cov) > 0).all()


def test_batched_predict_and_update_equal_one_track_at_a_time():
    kf = KalmanFilter("xywh")
    xyxy = np.array([[0, 0, 40, 20], [100, 50, 180, 130], [300, 10, 310, 50]], float)
    mean, cov = kf.initiate(xyxy_to_measurement(xyxy, "xywh"))
    mean[:, 4:] = [[1, 2, 0.1, 0], [-3, 0, 0, 0.2], [0, 0, 0, 0]]
    batch_mean, batch_cov = kf.predict(mean, cov)
    z = xyxy_to_measurement(xyxy + 2.0, "xywh")
    batch_mean, batch_cov = kf.update(batch_mean, batch_cov, z)
    for i in range(3):
        m, c = kf.predict(mean[i : i + 1], cov[i : i + 1])
        m, c = kf.update(m, c, z[i : i + 1])
        np.testing.assert_allclose(batch_mean[i], m[0])
        np.testing.assert_allclose(batch_cov[i], c[0])


def test_xywh_noise_scales_with_width_for_width_terms_and_height_for_height_terms():
    kf = KalmanFilter("xywh")
    _, cov = kf.initiate(np.array([[50.0, 50.0, 200.0, 20.0]]))  # u, v, w, h: a wide box
    std = np.sqrt(np.diag(cov[0]))
    assert std[0] == pytest.approx(2 / 20 * 200) and std[2] == pytest.approx(2 / 20 * 200)  # u, w: width
    assert std[1] == pytest.approx(2 / 20 * 20) and std[3] == pytest.approx(2 / 20 * 20)  # v, h: height
    # a newborn's centre velocity is unknown up to about a box per frame (std half a box), its size velocity
    # keeps DeepSORT's ten times the per-frame process noise
    assert std[4] == pytest.approx(200 / 2) and std[5] == pytest.approx(20 / 2)
    assert std[6] == pytest.approx(10 / 160 * 200) and std[7] == pytest.approx(10 / 160 * 20)


def test_xyah_aspect_terms_use_small_constants_and_the_rest_scales_with_height():
    kf = KalmanFilter("xyah")
    _, cov = kf.initiate(np.array([[50.0, 50.0, 10.0, 20.0]]))  # u, v, a, h
    std = np.sqrt(np.diag(cov[0]))
    assert std[2] == pytest.approx(1e-2) and std[6] == pytest.approx(1e-5)
    np.testing.assert_allclose(std[[0, 1, 3]], 2 / 20 * 20)
    _, innovation = kf.project(*kf.initiate(np.array([[50.0, 50.0, 10.0, 20.0]])))
    assert innovation[0, 2, 2] == pytest.approx(1e-2**2 + 1e-1**2)  # aspect: state std 1e-2, measurement 1e-1


def test_gating_distance_is_the_squared_mahalanobis_distance_of_eq_11():
    kf = KalmanFilter("xywh")
    mean, cov = kf.predict(*kf.initiate(np.array([[100.0, 100.0, 40.0, 30.0], [300.0, 80.0, 20.0, 20.0]])))
    z = np.array([[103.0, 99.0, 42.0, 30.0], [200.0, 200.0, 40.0, 40.0], [301.0, 80.0, 20.0, 21.0]])
    got = kf.gating_distance(mean, cov, z)
    projected, s = kf.project(mean, cov)
    for t in range(2):
        for n in range(3):
            d = z[n] - projected[t]
            assert got[t, n] == pytest.approx(d @ np.linalg.inv(s[t]) @ d)
    assert got.shape == (2, 3)
    assert got[0, 0] < 9.4877 < got[0, 1]  # a nearby box passes the 0.95 gate, a far one does not


@pytest.mark.parametrize("kf_state", ["xywh", "xyah"])
def test_measurement_round_trip(kf_state):
    xyxy = np.array([[10.0, 20.0, 50.0, 35.0], [0.0, 0.0, 1.0, 3.0]])
    np.testing.assert_allclose(measurement_to_xyxy(xyxy_to_measurement(xyxy, kf_state), kf_state), xyxy)


def test_unknown_state_is_a_config_error_naming_the_field():
    with pytest.raises(ConfigError, match="tracker.kf"):
        KalmanFilter("xyxy")


@pytest.mark.parametrize("kf_state", ["xywh", "xyah"])
def test_a_newborn_gates_a_fast_second_detection_and_learns_most_of_its_velocity(kf_state):
    # a 66 x 39 px car moving 22 px/frame at 10 fps: outside IoU range of its zero-velocity prediction
    kf = KalmanFilter(kf_state)
    first = np.array([[100.0, 200.0, 166.0, 239.0]])
    mean, cov = kf.predict(*kf.initiate(xyxy_to_measurement(first, kf_state)))
    second = xyxy_to_measurement(first + [22.0, 0.0, 22.0, 0.0], kf_state)
    assert kf.gating_distance(mean, cov, second)[0, 0] < 9.4877  # inside the 0.95 gate
    mean, cov = kf.update(mean, cov, second)
    assert mean[0, 4] > 0.8 * 22.0  # close to two-point differencing
    mean, _ = kf.predict(mean, cov)
    third = first + [44.0, 0.0, 44.0, 0.0]
    assert np.abs(measurement_to_xyxy(mean, kf_state) - third).max() < 5.0  # back within IoU range
