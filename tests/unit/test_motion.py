"""Motion models: Jacobians against finite differences, turn kinematics, process noise."""

import math

import numpy as np
import pytest

from isjc_cosim.isjc.tracking.motion import make_model, transition_matrix
from isjc_cosim.scenario import Scenario

P = Scenario().tracker


def _fd_jacobian(f, x, h=1e-6):
    J = np.zeros((len(x), len(x)))
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = h * max(1.0, abs(x[k]))
        J[:, k] = (f(x + e) - f(x - e)) / (2 * e[k])
    return J


@pytest.mark.parametrize("name,x", [
    ("cv", [10.0, -20.0, 100.0, 22.0, -3.0, 0.5]),
    ("ct", [10.0, -20.0, 100.0, 22.0, -3.0, 0.5, math.radians(15)]),
    ("ct", [10.0, -20.0, 100.0, 22.0, -3.0, 0.5, -math.radians(40)]),
    ("ct", [10.0, -20.0, 100.0, 22.0, -3.0, 0.5, 3e-6]),            # series branch
    ("ca", [10.0, -20.0, 100.0, 22.0, -3.0, 0.5, 1.0, -2.0, 0.3]),
])
def test_jacobian_matches_finite_differences(name, x):
    m = make_model(name, 1.0, P)
    x = np.array(x)
    assert np.allclose(m.jacobian(x), _fd_jacobian(m.f, x), rtol=1e-6, atol=1e-6)


def test_ct_is_cv_at_zero_rate_and_turns_at_constant_speed():
    ct, cv = make_model("ct", 1.0, P), make_model("cv", 1.0, P)
    x = np.array([0.0, 0.0, 100.0, 22.0, 0.0, 1.0, 0.0])
    assert np.allclose(ct.f(x)[:6], cv.f(x[:6]), atol=1e-12)
    w = math.radians(15.0)
    x[6] = w
    y = x.copy()
    for _ in range(24):                       # 24 s at 15 deg/s: 360 deg
        y = ct.f(y)
    assert np.hypot(*y[3:5]) == pytest.approx(22.0, rel=1e-12)
    assert np.allclose(y[:2], x[:2], atol=1e-9)                 # a closed circle
    assert y[2] == pytest.approx(100.0 + 24.0)
    one = ct.f(x)
    # counter-clockwise: heading east -> turns towards north
    assert math.atan2(one[4], one[3]) == pytest.approx(w)
    # the chord of the circle of radius v / w
    r = 22.0 / w
    assert np.hypot(*one[:2]) == pytest.approx(2 * r * math.sin(w / 2), rel=1e-12)


def test_ca_integrates_constant_acceleration_exactly():
    ca = make_model("ca", 0.5, P)
    x = np.array([0, 0, 0, 1.0, 2.0, 3.0, 0.4, -0.2, 0.1])
    y = x.copy()
    for _ in range(8):
        y = ca.f(y)
    t = 4.0
    assert np.allclose(y[:3], x[3:6] * t + 0.5 * x[6:] * t * t)
    assert np.allclose(y[3:6], x[3:6] + x[6:] * t)


@pytest.mark.parametrize("name", ["cv", "ct", "ca"])
def test_process_noise_is_psd_and_cv_block_is_eq10(name):
    m = make_model(name, 1.0, P)
    assert np.all(np.linalg.eigvalsh(m.Q) > -1e-12)
    assert m.Q.shape == (m.dim, m.dim)
    if name != "ca":
        assert np.allclose(m.Q[3:6, 3:6], P.accel_psd * np.eye(3))     # velocity variance q delta
    assert np.allclose(make_model("cv", 2.0, P).F, transition_matrix(2.0))


def test_ct_follows_accel_psd_unless_given_its_own():
    """ct_accel_psd = 0 (default): the CT model's white acceleration is accel_psd; set, an
    IMM's quiet cv mode and its maneuvering ct mode take their own q."""
    sc = Scenario().replace(**{"tracker.accel_psd": 1e-5})
    assert np.allclose(make_model("ct", 1.0, sc.tracker).Q[:6, :6],
                       make_model("cv", 1.0, sc.tracker).Q)
    sc = sc.replace(**{"tracker.ct_accel_psd": 3.0})
    cv, ct = (make_model(n, 1.0, sc.tracker) for n in ("cv", "ct"))
    assert np.allclose(cv.Q[3:6, 3:6], 1e-5 * np.eye(3))
    assert np.allclose(ct.Q[3:6, 3:6], 3.0 * np.eye(3))
    assert np.allclose(ct.Q[:6, :6] / 3.0, cv.Q / 1e-5)      # the same white-noise shape


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("dt,var", [(1.0, 2.0), (0.37, 0.013), (2.5, 7.0)])
def test_white_noise_q_equals_filterpys(dim, dt, var):
    """The local discrete white-noise Q is filterpy's, entry for entry (an independent
    implementation of the same formula, imported only here)."""
    from filterpy.common import Q_discrete_white_noise

    from isjc_cosim.isjc.tracking.motion import discrete_white_noise
    ref = Q_discrete_white_noise(dim=dim, dt=dt, var=var, block_size=3, order_by_dim=False)
    assert np.array_equal(discrete_white_noise(dim, dt, var, 3), ref)
