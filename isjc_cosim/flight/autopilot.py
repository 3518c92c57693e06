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
        values = (s.phi, s.theta, s.p, s.q, s.r, s.alpha, s.beta, s.airspeed, s.h)
        self.fly(1, [lambda v=v: v for v in values], None, None, None, roll_c, h_c, v_c)
        return self.out

    def fly(self, n: int, sensors, commands, advance, agl, roll_c: float, h_c: float,
            v_c: float, *, airspeed_scale: float = 1.0, h_offset: float = 0.0):
        """``n`` FDM-rate steps of the loops holding the set-points (the lockstep loop's
        form, with the gains, the loop state and the I/O in locals).

        Each step reads ``sensors`` (nine callables: phi, theta, p, q, r, alpha, beta,
        then the airspeed as ``airspeed() * airspeed_scale`` and the height as
        ``h() - h_offset``), hands the four commands to ``commands`` (callables: elevator,
        aileron, rudder, throttle; None: only :attr:`out` holds them), and calls
        ``advance()`` (the FDM step; False stops with RuntimeError).  Before every step
        but the first ``agl()`` gives the height above ground [m]; at one that is not
        > 0 (NaN included) it stops before stepping.

        Returns ``(steps flown, lowest AGL read [m], the AGL that stopped it or None)``.
        """
        g, dt = self.g, self.dt
        kp_phi, ki_phi, kd_phi = g.kp_phi, g.ki_phi, g.kd_phi
        k_h, ki_h, gmax = g.k_h, g.ki_h, g.gamma_max_rad
        w = dt / g.alpha_tau_s                      # the low-pass weight, min(1, dt / tau)
        w = w if w < 1.0 else 1.0
        kp_theta, ki_theta, kq, k_turn = g.kp_theta, g.ki_theta, g.kq, g.k_turn_elev
        k_beta, ki_beta, k_r, k_ari = g.k_beta, g.ki_beta, g.k_r, g.k_ari
        kp_v, ki_v, k_ff, v_ref = g.kp_v, g.ki_v, g.throttle_ff_per_mps, g.v_ff_ref_mps
        tmin, tmax = g.throttle_min, g.throttle_max
        cos, sin = math.cos, math.sin
        get_phi, get_theta, get_p, get_q, get_r, get_alpha, get_beta, get_v, get_h = sensors
        i_phi, i_h, i_theta, i_beta, i_v = self.i_phi, self.i_h, self.i_theta, self.i_beta, self.i_v
        alpha_f = self.alpha_f
        low, bad = math.inf, None
        k = 0
        try:
            while True:
                phi = get_phi()
                airspeed = get_v() * airspeed_scale
                V = airspeed if airspeed > 5.0 else 5.0
                # --- roll
                e_phi = roll_c - phi
                a_raw = i_phi + kp_phi * e_phi - kd_phi * get_p()
                if -1.0 < a_raw < 1.0:
                    i_phi += ki_phi * e_phi * dt
                aileron = -1.0 if a_raw < -1.0 else 1.0 if a_raw > 1.0 else a_raw
                # --- altitude -> flight-path angle -> pitch
                e_h = h_c - (get_h() - h_offset)
                gam_raw = k_h * e_h + i_h
                if -gmax < gam_raw < gmax:
                    i_h += ki_h * e_h * dt
                gamma_c = -gmax if gam_raw < -gmax else gmax if gam_raw > gmax else gam_raw
                alpha_f += (get_alpha() - alpha_f) * w
                cphi = cos(phi)
                sphi = sin(phi)
                e_th = gamma_c + alpha_f * cphi - get_theta()
                cp = cphi if cphi > 0.2 else 0.2
                q_turn = G0 / V * sphi * sphi / cp
                e_raw = (i_theta - kp_theta * e_th + kq * (get_q() - q_turn)
                         - k_turn * (1.0 / cp - 1.0))
                if -1.0 < e_raw < 1.0:
                    i_theta -= ki_theta * e_th * dt
                elevator = -1.0 if e_raw < -1.0 else 1.0 if e_raw > 1.0 else e_raw
                # --- turn coordination / yaw damping
                beta = get_beta()
                r_raw = (i_beta - k_beta * beta + k_r * (get_r() - G0 / V * sphi)
                         - k_ari * aileron)
                if -1.0 < r_raw < 1.0:
                    i_beta -= ki_beta * beta * dt
                rudder = -1.0 if r_raw < -1.0 else 1.0 if r_raw > 1.0 else r_raw
                # --- airspeed -> throttle
                e_v = v_c - airspeed
                t_raw = i_v + kp_v * e_v + k_ff * (v_c - v_ref)
                if tmin < t_raw < tmax or (t_raw >= tmax and e_v < 0) or (t_raw <= tmin and e_v > 0):
                    i_v += ki_v * e_v * dt
                throttle = tmin if t_raw < tmin else tmax if t_raw > tmax else t_raw
                if commands is not None:
                    set_e, set_a, set_r, set_t = commands
                    set_e(elevator)
                    set_a(aileron)
                    set_r(rudder)
                    set_t(throttle)
                if advance is not None and not advance():
                    self.out = (elevator, aileron, rudder, throttle)
                    raise RuntimeError("JSBSim stopped")
                k += 1
                if k >= n:
                    break
                h_agl = agl()
                if not h_agl > 0.0:
                    bad = h_agl
                    break
                if h_agl < low:
                    low = h_agl
        finally:
            self.i_phi, self.i_h, self.i_theta, self.i_beta, self.i_v = i_phi, i_h, i_theta, i_beta, i_v
            self.alpha_f = alpha_f
            if k:
                self.out = (elevator, aileron, rudder, throttle)
        return k, low, bad
