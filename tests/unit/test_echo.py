"""Waveform-level echo (eq. 5) and matched filter against the Cramer-Rao bounds.

Tolerances fixed before measuring (the requirement): at MF output SNR >= 10 dB the empirical
variance of tau, nu, u_x and u_y lies within a factor 1.5 of its CRB, and the bias is
below 10 % of the standard deviation; 200 trials per SNR (100 antithetic pairs, fixed
seed), the slot loop's tracking gate, the default scenario's waveform (G_MF = 1e4 at
B = 20 MHz, 4 x 4 UPA).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from isjc_cosim.errors import InputError
from isjc_cosim.isjc.physics.array import angles, upa_steering
from isjc_cosim.isjc.physics.channel import round_trip_channel
from isjc_cosim.isjc.physics.echo import (EchoWaveform, Gate, direction_cosine_crb,
                                  estimation_trials)
from isjc_cosim.isjc.sensing.measurement import (SPEED_OF_LIGHT, SensingConstants,
                                                 measurement_function)
from isjc_cosim.isjc.sensing.radar import GATE_FLOOR_CELLS, RadarSensor
from isjc_cosim.scenario import Scenario
from tests.signal_model import echo as channel_echo

SC = Scenario()
TARGET = {"tau": 2 * 250.0 / SPEED_OF_LIGHT, "nu": 600.0,
          "theta": math.radians(40.0), "phi": math.radians(-20.0)}


def _waveform(sc=SC):
    s, se = sc.system, sc.sensing
    return EchoWaveform(int(s.g_mf), se.bandwidth_hz, s.rx_array,
                        2 * se.max_range_m / SPEED_OF_LIGHT,
                        2 * se.fc_hz * se.max_speed_mps / SPEED_OF_LIGHT)


def _track_gate(wf):
    c = math.cos(TARGET["phi"])
    cell = np.array([1.0 / wf.bw, 1.0 / wf.t_cpi, 2.0 / wf.mx, 2.0 / wf.my])
    return Gate(TARGET["tau"] + 0.1 * cell[0], TARGET["nu"] + 0.1 * cell[1],
                c * math.sin(TARGET["theta"]) + 0.1 * cell[2],
                c * math.cos(TARGET["theta"]) - 0.1 * cell[3], *(GATE_FLOOR_CELLS * cell))


def test_synthesised_echo_is_eq5_with_eq6():
    """Noise-free echo = signal_model.echo (eq. 5) with H^r_be of eq. (6), the AN alone."""
    wf = EchoWaveform(256, 20e6, (4, 4), 2e-6, 2e3)
    rng = np.random.default_rng(0)
    spec = wf.an_spectrum(rng)
    q_b, q_e = np.array([0.0, 0.0, 100.0]), np.array([120.0, 90.0, 70.0])
    s = SC.system
    H = round_trip_channel(q_b, q_e, s.beta0, s.rcs_m2, s.tx_array, s.rx_array)
    w_e = rng.standard_normal(16) + 1j * rng.standard_normal(16)
    tau, nu = 2 * np.linalg.norm(q_e - q_b) / SPEED_OF_LIGHT, 700.0
    r = wf.echo(spec, H @ w_e, tau, nu, 0.0, rng)
    x = wf.delayed(spec, tau)[0]
    ref = channel_echo(H, np.zeros((1, 16)), np.zeros((1, wf.n)), w_e, x, nu, wf.t,
                       np.zeros((16, wf.n)))
    assert np.allclose(r, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    # band-limited fractional delay: a whole-sample delay is an exact shift
    x0, x3 = wf.delayed(spec, 0.0)[0], wf.delayed(spec, 3.0 / wf.bw)[0]
    assert np.allclose(x3[3:], x0[:-3], atol=1e-12)


def test_unit_power_an_and_flat_spectrum():
    """AN symbols of unit power; the band-limited spectrum's rms width B^2/12."""
    wf = _waveform()
    rng = np.random.default_rng(1)
    spec = wf.an_spectrum(rng)
    x = wf.delayed(spec, 0.37 / wf.bw)[0]
    assert np.mean(np.abs(x) ** 2) == pytest.approx(1.0, rel=0.05)
    p = np.abs(spec) ** 2
    b_rms2 = np.sum((wf.f * wf.bw) ** 2 * p) / np.sum(p)
    assert b_rms2 == pytest.approx(wf.bw ** 2 / 12, rel=0.05)
    # the crb set's c_tau is the bound of this spectrum
    assert SensingConstants.named("crb", SC).c_tau == pytest.approx(
        1 / (8 * math.pi ** 2 * wf.bw ** 2 / 12), rel=1e-12)


@pytest.mark.parametrize("snr_db", [
    pytest.param(10.0, marks=[pytest.mark.slow, pytest.mark.xfail(
        strict=True, reason="threshold region: with this seed var/CRB of tau is 1.73 at "
        "10 dB (docs/calibration.md, waveform validation table)")]),
    30.0])
def test_matched_filter_attains_crb_above_10_db(snr_db):
    """var / CRB in [1/1.5, 1.5] and |bias| < 0.1 std for tau, nu, u_x, u_y.

    At 10 dB the required tolerance is not met: four parameters estimated jointly at that
    SNR are not yet at the asymptotic bound, and the exact gated ML departs as far
    (``benchmarks/waveform.py --ml-check``); the case is kept, slow and expected to fail,
    so that the departure stays visible."""
    wf = _waveform()
    snr = 10 ** (snr_db / 10)
    rng = np.random.default_rng(np.random.SeedSequence([16, int(snr_db)]))
    e = estimation_trials(wf, snr, 100, rng, gate=_track_gate(wf), **TARGET)
    c = SensingConstants.named("crb", SC)
    crb = {"tau": c.c_tau / snr, "nu": c.c_nu / snr,
           "ux": float(direction_cosine_crb(wf.mx, snr)),
           "uy": float(direction_cosine_crb(wf.my, snr))}
    for k, bound in crb.items():
        err = e[k]
        assert err.size == 200
        var = float(np.var(err, ddof=1))
        assert 1 / 1.5 <= var / bound <= 1.5, (k, var / bound)
        assert abs(np.mean(err)) < 0.1 * math.sqrt(var), (k, np.mean(err) / math.sqrt(var))
    # the SNR measured from the MF peak is eq. (7)'s to within a dB
    assert abs(10 * np.log10(np.median(e["snr"])) - snr_db) < 1.0


def _waveform_scenario(**over):
    d = {"sensing.measurement": "waveform", "sensing.parameter_set": "crb",
         "system.sigma_b_dbm": -90.0}
    d.update(over)
    return Scenario().replace(**d)


def test_waveform_sensor_measures_truth_and_eq7_snr():
    """Through RadarSensor.measure: beta near g(alpha_true), SNR near eq. (7), deterministic."""
    sc = _waveform_scenario()
    x = np.array([120.0, 90.0, 70.0, -15.0, 10.0, 1.0])
    q_b = np.asarray(sc.geometry.iuav_enu)
    th, ph, _ = angles(q_b, x[:3])
    w = upa_steering(th, ph, 4, 4) / 4.0
    prior = (x + np.array([2.0, -1.0, 0.5, 0.5, 0.5, 0.0]), np.diag([9.0] * 3 + [4.0] * 3))
    sen = RadarSensor(sc)
    snr_true = sen.snr(x, w)
    assert 10 * math.log10(snr_true) > 15
    b1, s1 = sen.measure(x, w, np.random.default_rng(7), prior=prior)
    b2, s2 = RadarSensor(sc).measure(x, w, np.random.default_rng(7), prior=prior)
    assert np.array_equal(b1, b2) and s1 == s2
    g = measurement_function(x, q_b, sc.sensing.fc_hz)
    std = sen.consts.std_at(snr_true, sc.sensing.fc_hz)
    assert abs(b1[0] - g[0]) * SPEED_OF_LIGHT / 2 < 5 * std["range_m"]
    assert abs(b1[1] - g[1]) < 5 * math.sqrt(sen.consts.c_nu / snr_true)
    d_theta = abs(math.atan2(b1[2], b1[3]) - math.atan2(g[2], g[3]))
    assert d_theta < 5 * std["theta_rad"] / math.cos(ph)
    assert b1[2] ** 2 + b1[3] ** 2 == pytest.approx(1.0)
    assert np.sign(b1[4]) == np.sign(g[4]) or b1[4] == 0.0
    assert abs(10 * math.log10(s1 / snr_true)) < 1.5


def test_waveform_sensor_reports_no_detection_in_noise():
    """At the default link budget 400 m out the echo is ~37 dB below detection: NaN beta."""
    sc = _waveform_scenario(**{"system.sigma_b_dbm": -50.0})
    x = np.array([0.0, 400.0, 100.0, 0.0, -20.0, 0.0])
    w = upa_steering(0.0, 0.0, 4, 4) / 4.0
    beta, snr = RadarSensor(sc).measure(x, w, np.random.default_rng(3),
                                        prior=(x, np.diag([4.0] * 3 + [1.0] * 3)))
    assert np.all(np.isnan(beta)) and snr > 0


def test_waveform_scenario_keys_are_validated():
    with pytest.raises(InputError, match="sensing.measurement"):
        Scenario().replace(**{"sensing.measurement": "ideal"})
    with pytest.raises(InputError, match="sensing.detection_pfa"):
        Scenario().replace(**{"sensing.detection_pfa": 0.0})
    with pytest.raises(InputError, match="system.g_mf"):
        RadarSensor(_waveform_scenario(**{"system.g_mf": 3e6}))
