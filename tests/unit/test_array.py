"""UPA steering vector and geometry angles (paper Sec. 2, contracts.md conventions)."""

import numpy as np

from isjc_cosim.isjc.physics.array import angles, direction_cosines, upa_steering


def test_unit_modulus_and_norm():
    rng = np.random.default_rng(0)
    th = rng.uniform(-np.pi, np.pi, 50)
    ph = rng.uniform(-np.pi / 2, np.pi / 2, 50)
    A = upa_steering(th, ph, 4, 3)
    assert A.shape == (50, 12)
    assert np.allclose(np.abs(A), 1.0)
    assert np.allclose(np.sum(np.abs(A) ** 2, axis=1), 12)


def test_phase_progression_along_axes():
    # target due east in the horizontal plane: u_x = 1, u_y = 0 -> phase pi * m_x
    A = upa_steering(np.pi / 2, 0.0, 4, 4).reshape(4, 4)
    assert np.allclose(A[1:, 0] / A[:-1, 0], np.exp(1j * np.pi))
    assert np.allclose(A[0, :], 1.0)                 # no progression along y
    # due north, 30 deg up: u_y = cos 30 deg, along the columns
    A = upa_steering(0.0, np.pi / 6, 4, 4).reshape(4, 4)
    step = np.angle(A[0, 1:] / A[0, :-1])
    assert np.allclose(step, np.pi * np.cos(np.pi / 6))


def test_angles_match_eq8_conventions():
    rng = np.random.default_rng(1)
    qb = np.array([0.0, 0.0, 100.0])
    q = rng.uniform(-300, 300, (100, 3))
    th, ph, d = angles(qb, q)
    r = q - qb
    rho = np.hypot(r[:, 0], r[:, 1])
    assert np.allclose(np.sin(th), r[:, 0] / rho)
    assert np.allclose(np.cos(th), r[:, 1] / rho)
    assert np.allclose(np.sin(ph), r[:, 2] / d)
    assert np.allclose(d, np.linalg.norm(r, axis=1))
    ux, uy = direction_cosines(th, ph)
    assert np.allclose(ux, r[:, 0] / d) and np.allclose(uy, r[:, 1] / d)


def test_beam_gain_maximal_at_own_direction():
    rng = np.random.default_rng(2)
    a0 = upa_steering(0.4, -0.3, 4, 4)
    th = rng.uniform(-np.pi, np.pi, 200)
    ph = rng.uniform(-np.pi / 2, np.pi / 2, 200)
    g = np.abs(upa_steering(th, ph, 4, 4).conj() @ a0) ** 2
    assert np.all(g <= 16 ** 2 + 1e-9)
    assert np.isclose(abs(np.vdot(a0, a0)) ** 2, 256)
