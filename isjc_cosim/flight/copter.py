"""Multirotor flight: set-points from a NavTarget, and the outer loops of the cascade.

The cascade (docs/model.md, "Multirotor"), after ArduCopter's position controller
(``AC_PosControl``) and attitude controller (``AC_AttitudeControl``):

* guidance (20 Hz), :class:`CopterGuidance`: a NavTarget becomes a position set-point
  p_sp on the path, a velocity feed-forward v_ff along it and a yaw.  On a leg the
  target speed is v_t = min(v_cruise, sqrt(v_end^2 + a_brake d)) with d the distance
  left (v_end = 0 where the vehicle must stop: a hold, a loiter, the end), its vertical
  part capped at the climb / descent rate; on a circle v_t = min(v_cruise, sqrt(a_lat R))
  tangentially.  The set-point speed follows v_t jerk-limited, as ArduCopter's S-curves:
  a_t = clip(K_s (v_t - v), +-a_brake), da/dt within +-J, dv/dt = a (K_s = J / a_brake);
* position (FDM rate): v_c = v_ff + K_p (p_sp + v_ff tau - p), tau the time since the
  guidance update (the target moves with its velocity), the correction capped at v_corr_max,
  horizontal |v_c| <= v_max, vertical within [-v_down, v_up];
* velocity: a_c = a_ff + K_v (v_c - v) + K_vi int(v_c - v), a_ff the set-point speed's
  rate along the path; the integrators hold while the lean or the collective saturates
  (anti-windup);
* acceleration -> attitude: thrust along m (a_c + g e_up), lean capped at tilt_max;
  theta_c = -atan2(a_fwd, g + a_z), phi_c = atan2(a_right cos(theta_c), g + a_z),
  T = m (g + a_z) / (cos(phi) cos(theta)) within [0, T_max];
* attitude: Euler-angle rates K_att (angle_c - angle), rate-limited, turned into body
  rates p = phidot - sin(theta) psidot, q = cos(phi) thetadot + sin(phi) cos(theta) psidot,
  r = -sin(phi) thetadot + cos(phi) cos(theta) psidot.

The body-rate loops, the mixer, the saturation and the motors are the flight control
system of the JSBSim model (``aircraft/quad/quad.xml``, ``make_quad.py``).  Plain
float arithmetic: this runs at the FDM rate inside the lockstep loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G0 = 9.80665


@dataclass(frozen=True)
class RotorcraftFigures:
    """The published figures of a multirotor and its FCS gains (``make_quad.py`` writes
    the JSBSim model from them; sources in docs/model.md)."""

    mass_kg: float
    inertia_kgm2: tuple          #: Ixx, Iyy, Izz
    rotors: tuple                #: (x forward, y right [m], spin +1 ccw seen from above)
    k_thrust: float              #: T = k_T w^2 [N s^2]
    k_moment_m: float            #: Q = k_M T [m]
    w_max_rps: float
    w_min_rps: float             #: idle spin
    tau_up_s: float              #: motor lag spinning up
    tau_down_s: float            #: and down
    k_drag: float                #: rotor drag F = -k_D w v_perp [N s / (m rad)]
    cda_m2: float                #: body drag area (ours)
    rate_kp: tuple               #: body-rate loop: alpha = K_P e + K_I int(e) [1/s, 1/s^2]
    rate_ki: tuple
    rate_i_limit: tuple          #: rad/s^2 the integrators may add

    @property
    def thrust_max_n(self) -> float:
        return len(self.rotors) * self.k_thrust * self.w_max_rps ** 2

    def mixer(self) -> list:
        """Rows of the inverse of rotor thrusts -> (T, L, M, N): a thrust T_i at body
        (x_i, y_i) along -z gives L = -y_i T_i, M = x_i T_i; a rotor spinning
        counter-clockwise seen from above drives the body clockwise, N = +k_M T_i."""
        import numpy as np
        A = np.array([[1.0] * len(self.rotors), [-y for _, y, _ in self.rotors],
                      [x for x, _, _ in self.rotors], [s * self.k_moment_m for _, _, s in self.rotors]])
        return np.linalg.inv(A).tolist()


#: 3DR Iris class, the PX4 SITL Gazebo ``iris`` model's figures (docs/model.md)
IRIS = RotorcraftFigures(
    mass_kg=1.5, inertia_kgm2=(0.029125, 0.029125, 0.055225),
    rotors=((0.13, 0.22, +1), (-0.13, -0.20, +1), (0.13, -0.22, -1), (-0.13, 0.20, -1)),
    k_thrust=5.84e-6, k_moment_m=0.06, w_max_rps=1100.0, w_min_rps=100.0,
    tau_up_s=0.0125, tau_down_s=0.025, k_drag=8.06428e-5, cda_m2=0.03,
    rate_kp=(20.0, 20.0, 8.0), rate_ki=(10.0, 10.0, 2.0), rate_i_limit=(8.0, 8.0, 2.0))


class PythonRateLoop:
    """The FCS of ``quad.xml`` (rate PI loops with integrator hold, X mixer with
    thrust-shift saturation) in Python: the reference the XML is checked and timed
    against (``benchmarks/copter_fcs.py``).  :meth:`step` returns the four rotor thrusts."""

    def __init__(self, fig: RotorcraftFigures, dt: float):
        self.f, self.dt = fig, float(dt)
        self.inv = fig.mixer()
        self.tmin, self.tmax = fig.k_thrust * fig.w_min_rps ** 2, fig.k_thrust * fig.w_max_rps ** 2
        self.i = [0.0, 0.0, 0.0]
        self.hold = False

    def step(self, thrust, pc, qc, rc, p, q, r):
        f = self.f
        e = (pc - p, qc - q, rc - r)
        cmd = [thrust]
        for k in range(3):
            if not self.hold:      # JSBSim's PID trigger: no integration while non-zero
                self.i[k] += f.rate_ki[k] * self.dt * e[k]
            lim = f.rate_i_limit[k]
            ik = -lim if self.i[k] < -lim else lim if self.i[k] > lim else self.i[k]
            cmd.append(f.inertia_kgm2[k] * (f.rate_kp[k] * e[k] + ik))
        raw = [sum(c * v for c, v in zip(row, cmd)) for row in self.inv]
        lo, hi = min(raw), max(raw)
        self.hold = lo < self.tmin or hi > self.tmax
        shift = max(0.0, hi - self.tmax) + min(0.0, lo - self.tmin)
        return [min(self.tmax, max(self.tmin, x - shift)) for x in raw]


@dataclass
class CopterParams:
    """Outer-loop gains and limits of the multirotor (values: docs/calibration.md)."""

    mass_kg: float = IRIS.mass_kg
    k_thrust: float = IRIS.k_thrust        #: rotor thrust coefficient [N s^2]
    thrust_max_n: float = IRIS.thrust_max_n
    kp_pos_xy: float = 1.0          #: 1/s (ArduCopter PSC_POSXY_P)
    kp_pos_z: float = 1.0           #: 1/s (PSC_POSZ_P)
    v_corr_max_mps: float = 5.0     #: most speed the position error may add
    kp_vel_xy: float = 2.0          #: 1/s (PSC_VELXY_P)
    ki_vel_xy: float = 1.0          #: 1/s^2 (PSC_VELXY_I)
    kp_vel_z: float = 4.0           #: 1/s
    ki_vel_z: float = 2.0           #: 1/s^2
    i_max_mps2: float = 3.0         #: most acceleration the velocity integrators hold
    tilt_max_deg: float = 30.0      #: lean limit (ArduCopter ANGLE_MAX 3000 cdeg)
    kp_att: float = 6.0             #: 1/s (roll/pitch angle P)
    kp_yaw: float = 3.0             #: 1/s
    rate_max_rps: float = 3.5       #: roll/pitch rate limit
    yaw_rate_max_rps: float = 1.5   #: yaw rate limit (~90 deg/s)
    v_max_mps: float = 15.0         #: horizontal speed limit
    v_up_mps: float = 5.0           #: climb rate
    v_down_mps: float = 3.0         #: descent rate
    a_brake_mps2: float = 2.5       #: deceleration planned into stops (WPNAV_ACCEL 250 cm/s^2)
    a_lat_mps2: float = 2.5         #: lateral acceleration planned on circles and corners
    jerk_mps3: float = 5.0          #: jerk limit of the speed set-point (PSC_JERK_XY 5 m/s^3)
    yaw_min_dist_m: float = 3.0     #: face the target only when farther than this


@dataclass
class CopterSetPoint:
    """Position (ENU) and velocity feed-forward set-points and a yaw (from north, cw)."""

    px: float
    py: float
    pz: float
    vx: float
    vy: float
    vz: float
    yaw_rad: float
    ax: float = 0.0     #: acceleration feed-forward (the set-point speed's rate along the path)
    ay: float = 0.0
    az: float = 0.0


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class CopterGuidance:
    """NavTarget -> :class:`CopterSetPoint` (module docstring)."""

    def __init__(self, params: CopterParams, dt: float):
        self.p = params
        self.dt = float(dt)
        self.yaw = None
        self.v = 0.0      # set-point speed along the path
        self.a = 0.0      # and its rate

    def _speed(self, v_t: float) -> float:
        """Advance the jerk-limited set-point speed one guidance step towards ``v_t``."""
        p, dt = self.p, self.dt
        a_t = max(-p.a_brake_mps2, min(p.a_brake_mps2, p.jerk_mps3 / p.a_brake_mps2 * (v_t - self.v)))
        da = p.jerk_mps3 * dt
        self.a = max(self.a - da, min(self.a + da, a_t))
        self.v = max(0.0, self.v + self.a * dt)
        if self.v <= 0.0 and self.a < 0.0:
            self.a = 0.0
        return self.v

    def update(self, nav, x, y, z, vx, vy, vz, yaw_now) -> CopterSetPoint:
        p = self.p
        if self.yaw is None:
            self.yaw = yaw_now
        tx, ty, tz = (float(v) for v in nav.target_enu)
        v_cruise = min(float(nav.airspeed_mps), p.v_max_mps)
        if nav.mode == "hold":
            self.v = self.a = 0.0
            return CopterSetPoint(tx, ty, tz, 0.0, 0.0, 0.0, self.yaw)
        if nav.mode == "loiter":
            R = float(nav.loiter_radius_m)
            rx, ry = x - tx, y - ty
            r = math.hypot(rx, ry)
            if r < 1e-6:
                rx, ry, r = 1.0, 0.0, 1.0
            ux, uy = rx / r, ry / r
            sx, sy = tx + R * ux, ty + R * uy              # nearest point on the circle
            v = self._speed(min(v_cruise, math.sqrt(p.a_lat_mps2 * R)))
            # tangent: clockwise seen from above turns (ux, uy) towards (uy, -ux)
            d = 1.0 if nav.loiter_cw else -1.0
            # closer than a radius away from the circle: fly along it; else head for it
            w = max(0.0, 1.0 - abs(r - R) / max(R, 1.0))
            fx, fy = d * uy * v * w, -d * ux * v * w
            self.yaw = math.atan2(fx, fy) if w > 0.5 else self._face(sx - x, sy - y)
            return CopterSetPoint(sx, sy, tz, fx, fy, 0.0, self.yaw)
        # a leg, straight in 3-D from prev to target
        ax, ay, az = (float(v) for v in nav.prev_enu)
        dx, dy, dz = tx - ax, ty - ay, tz - az
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        if L < 1e-6:
            return CopterSetPoint(tx, ty, tz, 0.0, 0.0, 0.0, self.yaw)
        ux, uy, uz = dx / L, dy / L, dz / L
        s = (x - ax) * ux + (y - ay) * uy + (z - az) * uz
        s = 0.0 if s < 0.0 else L if s > L else s
        left = L - s
        v_end = min(float(getattr(nav, "end_speed_mps", 0.0)), v_cruise)
        # braking planned at half the limit: the jerk-limited speed lags the profile
        v = min(v_cruise, math.sqrt(v_end * v_end + p.a_brake_mps2 * left))
        if uz > 1e-9:
            v = min(v, p.v_up_mps / uz)
        elif uz < -1e-9:
            v = min(v, p.v_down_mps / -uz)
        v = self._speed(v)
        h = math.hypot(tx - x, ty - y)
        if h > p.yaw_min_dist_m:
            self.yaw = self._face(tx - x, ty - y)
        a = self.a
        return CopterSetPoint(ax + s * ux, ay + s * uy, az + s * uz, v * ux, v * uy, v * uz,
                              self.yaw, a * ux, a * uy, a * uz)

    def _face(self, de, dn):
        return math.atan2(de, dn)


class CopterController:
    """Position, velocity and attitude loops; :meth:`step` returns (thrust N, p, q, r)."""

    def __init__(self, params: CopterParams, dt: float):
        self.p = params
        self.dt = float(dt)
        self.ix = self.iy = self.iz = 0.0
        self._sp, self._tau = None, 0.0
        self.tan_tilt = math.tan(math.radians(params.tilt_max_deg))

    def step(self, sp: CopterSetPoint, x, y, z, vx, vy, vz, phi, theta, psi):
        p, dt = self.p, self.dt
        # the position target moves with the velocity target between guidance updates
        # (a set-point held still for a guidance period would lag the vehicle along the path)
        if sp is not self._sp:
            self._sp, self._tau = sp, 0.0
        else:
            self._tau += dt
        tau = self._tau
        spx, spy, spz = sp.px + sp.vx * tau, sp.py + sp.vy * tau, sp.pz + sp.vz * tau
        # --- position -> velocity
        cx, cy = p.kp_pos_xy * (spx - x), p.kp_pos_xy * (spy - y)
        c = math.hypot(cx, cy)
        if c > p.v_corr_max_mps:
            cx, cy = cx * p.v_corr_max_mps / c, cy * p.v_corr_max_mps / c
        vcx, vcy = sp.vx + cx, sp.vy + cy
        vh = math.hypot(vcx, vcy)
        if vh > p.v_max_mps:
            vcx, vcy = vcx * p.v_max_mps / vh, vcy * p.v_max_mps / vh
        vcz = sp.vz + p.kp_pos_z * (spz - z)
        vcz = -p.v_down_mps if vcz < -p.v_down_mps else p.v_up_mps if vcz > p.v_up_mps else vcz
        # --- velocity -> acceleration (PI), anti-windup below
        ex, ey, ez = vcx - vx, vcy - vy, vcz - vz
        ax = p.kp_vel_xy * ex + self.ix + sp.ax
        ay = p.kp_vel_xy * ey + self.iy + sp.ay
        az = p.kp_vel_z * ez + self.iz + sp.az
        # vertical first: never ask for less than free fall, nor more than the rotors give
        az_max = p.thrust_max_n / p.mass_kg * 0.9 - G0
        z_sat = az < -0.8 * G0 or az > az_max
        az = -0.8 * G0 if az < -0.8 * G0 else az_max if az > az_max else az
        a_h_max = (G0 + az) * self.tan_tilt
        ah = math.hypot(ax, ay)
        h_sat = ah > a_h_max
        if h_sat:
            ax, ay = ax * a_h_max / ah, ay * a_h_max / ah
        im = p.i_max_mps2
        if not h_sat:
            self.ix = max(-im, min(im, self.ix + p.ki_vel_xy * ex * dt))
            self.iy = max(-im, min(im, self.iy + p.ki_vel_xy * ey * dt))
        if not z_sat:
            self.iz = max(-im, min(im, self.iz + p.ki_vel_z * ez * dt))
        # --- acceleration -> attitude and collective
        cps, sps = math.cos(psi), math.sin(psi)
        a_fwd = ay * cps + ax * sps          # ENU: x east, y north
        a_rgt = -ay * sps + ax * cps
        gz = G0 + az
        th_c = -math.atan2(a_fwd, gz)
        ph_c = math.atan2(a_rgt * math.cos(th_c), gz)
        cph, sph = math.cos(phi), math.sin(phi)
        cth, sth = math.cos(theta), math.sin(theta)
        tilt = max(cph * cth, 0.5)
        thrust = p.mass_kg * gz / tilt
        thrust = 0.0 if thrust < 0.0 else p.thrust_max_n if thrust > p.thrust_max_n else thrust
        # --- attitude -> body rates
        rm, ym = p.rate_max_rps, p.yaw_rate_max_rps
        phd = max(-rm, min(rm, p.kp_att * (ph_c - phi)))
        thd = max(-rm, min(rm, p.kp_att * (th_c - theta)))
        psd = max(-ym, min(ym, p.kp_yaw * _wrap(sp.yaw_rad - psi)))
        return (thrust, phd - sth * psd, cph * thd + sph * cth * psd,
                -sph * thd + cph * cth * psd)
