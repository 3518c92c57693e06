"""Inner loops: bank, pitch / flight-path angle, turn coordination, airspeed.

Successive loop closure after Beard & McLain (2012), Ch. 6, run at the FDM rate and
writing JSBSim's normalised commands (``fcs/*-cmd-norm``, -1..1; throttle 0..1), so the
same loops fly our Aerosonde and any JSBSim aircraft with the standard FCS inputs:

* roll:      da = da0 + Kp_phi (phi_c - phi) + Ki_phi int(phi_c - phi) - Kd_phi p
* altitude:  gamma_c = clip(K_h (h_c - h) + Ki_h int(h_c - h), +-gamma_max)
* pitch:     theta_c = gamma_c + alpha_f cos(phi)   (theta = gamma + alpha cos phi for beta = 0;
             alpha_f is alpha low-pass filtered)
             de = de0 - Kp_th (theta_c - theta) - Ki_th int(theta_c - theta) + Kq (q - q_turn)
                  - K_n (1/cos(phi) - 1)
             with q_turn = (g / V) sin(phi) tan(phi), the body pitch rate of a level turn, and
             K_n the elevator a turn of load factor n needs beyond level flight
* yaw:       dr = dr0 - Kb beta - Ki_b int(beta) + Kr (r - r_turn) - K_ari da,
             r_turn = (g / V) sin(phi) (sideslip hold, yaw damper about the coordinated-turn
             yaw rate, and an aileron-rudder interconnect against adverse yaw)
* airspeed:  dt = dt0 + Kp_V (V_c - V) + Ki_V int(V_c - V) + K_ff (V_c - V_ref), clipped
             to [0, 1] (K_ff: the slope of the trim throttle with airspeed)

Signs follow JSBSim (positive elevator nose down, positive aileron roll right, positive
rudder nose left as in c172x and Beard).  Integrators stop while their output saturates.
Gains: :class:`AutopilotGains` (values and reasoning in ``docs/calibration.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G0 = 9.80665


@dataclass
class AutopilotGains:
    """Gains in normalised command units per rad (or per m, per m/s)."""

    kp_phi: float = 4.0
    ki_phi: float = 0.5
    kd_phi: float = 0.25
    k_h: float = 0.012          # rad of gamma per m of altitude error
    ki_h: float = 0.0015        # rad / (m s)
    gamma_max_rad: float = math.radians(12.0)
    alpha_tau_s: float = 1.0    # low-pass of alpha in the pitch feed-forward
    kp_theta: float = 3.0
    ki_theta: float = 1.5
    kq: float = 0.6
    k_beta: float = 6.0
    ki_beta: float = 1.0
    k_r: float = 0.5
    k_ari: float = 0.5          # aileron-rudder interconnect against adverse yaw (C_n_da, C_n_p)
    k_turn_elev: float = 0.6    # elevator feed-forward per unit of (load factor - 1)
    kp_v: float = 0.1
    ki_v: float = 0.03
    throttle_ff_per_mps: float = 0.028   # d(trim throttle)/dV about v_ff_ref (measured, Aerosonde)
    v_ff_ref_mps: float = 23.0
    throttle_min: float = 0.0
    throttle_max: float = 1.0


@dataclass
class Sensors:
    """The aircraft state the inner loops read (SI units)."""

    phi: float
    theta: float
    p: float
    q: float
    r: float
    alpha: float
    beta: float
    airspeed: float
    h: float
    hdot: float


class Autopilot:
    """The inner loops of the module docstring, with state (integrators, filters)."""

    def __init__(self, gains: AutopilotGains, dt: float, *, elevator0=0.0, aileron0=0.0,
                 rudder0=0.0, throttle0=0.6, alpha0=0.05):
        self.g = gains
        self.dt = float(dt)
        self.i_phi = aileron0
        self.i_theta = elevator0
        self.i_beta = rudder0
        self.i_v = throttle0
        self.i_h = 0.0
        self.alpha_f = alpha0
        self.out = (elevator0, aileron0, rudder0, throttle0)

    def step(self, s: Sensors, roll_c: float, h_c: float, v_c: float):
        """One FDM-rate step; returns (elevator, aileron, rudder, throttle) commands."""
        return self.step_values(s.phi, s.theta, s.p, s.q, s.r, s.alpha, s.beta, s.airspeed, s.h,
                                roll_c, h_c, v_c)

    def step_values(self, phi, theta, p, q, r, alpha, beta, airspeed, h,
                    roll_c: float, h_c: float, v_c: float):
        """:meth:`step` from the sensor values themselves (the lockstep loop's form: no
        :class:`Sensors` per FDM step)."""
        g, dt = self.g, self.dt
        i_phi, i_h, i_theta, i_beta, i_v = self.i_phi, self.i_h, self.i_theta, self.i_beta, self.i_v
        alpha_f = self.alpha_f
        V = airspeed if airspeed > 5.0 else 5.0
        # --- roll
        e_phi = roll_c - phi
        a_raw = i_phi + g.kp_phi * e_phi - g.kd_phi * p
        if -1.0 < a_raw < 1.0:
            i_phi += g.ki_phi * e_phi * dt
        aileron = -1.0 if a_raw < -1.0 else 1.0 if a_raw > 1.0 else a_raw
        # --- altitude -> flight-path angle -> pitch
        e_h = h_c - h
        gmax = g.gamma_max_rad
        gam_raw = g.k_h * e_h + i_h
        if -gmax < gam_raw < gmax:
            i_h += g.ki_h * e_h * dt
        gamma_c = -gmax if gam_raw < -gmax else gmax if gam_raw > gmax else gam_raw
        w = dt / g.alpha_tau_s                      # min(1, dt / tau) without the call
        alpha_f += (alpha - alpha_f) * (w if w < 1.0 else 1.0)
        cphi = math.cos(phi)
        sphi = math.sin(phi)
        e_th = gamma_c + alpha_f * cphi - theta
        cp = cphi if cphi > 0.2 else 0.2
        q_turn = G0 / V * sphi * sphi / cp
        e_raw = (i_theta - g.kp_theta * e_th + g.kq * (q - q_turn)
                 - g.k_turn_elev * (1.0 / cp - 1.0))
        if -1.0 < e_raw < 1.0:
            i_theta -= g.ki_theta * e_th * dt
        elevator = -1.0 if e_raw < -1.0 else 1.0 if e_raw > 1.0 else e_raw
        # --- turn coordination / yaw damping
        r_raw = (i_beta - g.k_beta * beta + g.k_r * (r - G0 / V * sphi)
                 - g.k_ari * aileron)
        if -1.0 < r_raw < 1.0:
            i_beta -= g.ki_beta * beta * dt
        rudder = -1.0 if r_raw < -1.0 else 1.0 if r_raw > 1.0 else r_raw
        # --- airspeed -> throttle
        e_v = v_c - airspeed
        t_raw = i_v + g.kp_v * e_v + g.throttle_ff_per_mps * (v_c - g.v_ff_ref_mps)
        tmin, tmax = g.throttle_min, g.throttle_max
        if tmin < t_raw < tmax or (t_raw >= tmax and e_v < 0) or (t_raw <= tmin and e_v > 0):
            i_v += g.ki_v * e_v * dt
        throttle = tmin if t_raw < tmin else tmax if t_raw > tmax else t_raw
        self.i_phi, self.i_h, self.i_theta, self.i_beta, self.i_v = i_phi, i_h, i_theta, i_beta, i_v
        self.alpha_f = alpha_f
        self.out = (elevator, aileron, rudder, throttle)
        return self.out
