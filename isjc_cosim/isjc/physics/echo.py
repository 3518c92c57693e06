"""Waveform-level echo of eq. (5) on the receive UPA and its matched filter (the MF of
Sec. 3.1, the unnumbered arg max between eqs. (7) and (8)).

One coherent processing interval (CPI) per slot: ``n`` = G_MF contiguous samples at rate
B (T = G_MF / B, the CPI the ``crb`` constants assume), on the Mx x My receive UPA.

Transmitted AN.  x(t) = sum_i a_i p(t - i/B) with a_i ~ CN(0, 1) and an ideal Nyquist
pulse (flat spectrum over [-B/2, B/2], B_rms^2 = B^2/12), generated as one period of
``m_per`` > n + max lag samples (odd, so no Nyquist bin): the receive window sees
x(t - tau) for t - tau back to -max_lag/B, i.e. AN sent before the window opens (the AN
runs through the slot), and the band-limited delay is exact in the DFT domain.

Echo (eq. 5 with eq. 6, AN only: the paper's MF uses the AN, and the user signals are
uncorrelated with it): r[m, k] = e^{j 2 pi nu t_k} (H^r_be w_e)_m x(k/B - tau) + v[m, k],
v ~ CN(0, sigma_b^2), t_k = (k - (n-1)/2)/B (time about the CPI centre, the instant of
the truth state), nu with the paper's sign of eq. (8).

Matched filter: chi(tau, nu, u) = sum_{m,k} conj(a_m(u)) r[m,k] e^{-j 2 pi nu t_k}
conj(x(k/B - tau)), u = (u_x, u_y) the direction cosines of the horizontal UPA
(``array.direction_cosines``).  Estimate = arg max |chi|^2:

1. range-Doppler by FFT: per Doppler hypothesis (grid 1/(DOPPLER_OVERSAMPLE T)) and
   antenna, the correlation over all lags by one FFT pair of length ``m_per``;
2. beam scan by a zero-padded 2-D spatial FFT (grid 2/(ANGLE_OVERSAMPLE M) in u), the
   visible region u_x^2 + u_y^2 <= 1 and the gate only;
3. parabolic interpolation on the grid, then Newton ascent of the exact |chi|^2 in the
   continuous (tau, nu, u_x, u_y) with analytic derivatives (sub-bin accuracy), kept in
   the gate: the estimate is the MF maximum over the gate (the search region).

SNR from the peak: |chi|^2 / (sigma_hat^2 M_r E) - 1, sigma_hat^2 the mean power of the
received samples (the echo is ~50 dB below the noise per sample), E = sum |x|^2 of the
reference in the window.  Detection: the normalised grid peak against
ln(N_cells / P_fa), N_cells the grid cells searched (union bound: P_fa <= the target).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from .array import direction_cosines, element_indices

#: Doppler grid of the range-Doppler map: this many hypotheses per 1/T
DOPPLER_OVERSAMPLE = 4
#: spatial FFT length per axis = ANGLE_OVERSAMPLE * M (beam grid 2/(4M) in u)
ANGLE_OVERSAMPLE = 4
#: decimated processing: a block lasts at most this many Doppler cycles at the window edge
BLOCK_PHASE = 1.0 / 16.0
#: Newton ascent: at most this many iterations on the exact |chi|^2
NEWTON_ITERATIONS = 8
#: ... or until every step is below this fraction of the CRB standard deviation
NEWTON_TOL = 0.02


def _rdot(r, h) -> np.ndarray:
    """r @ h.T for complex r (M, n), h (k, n) through one real matrix product.

    ``r`` may be given as its stacked real form (2M, n) = [Re r; Im r] (see ``estimate``);
    complex BLAS with a short inner dimension is an order of magnitude slower here."""
    rs = r if np.isrealobj(r) else np.vstack([r.real, r.imag])
    m = rs.shape[0] // 2
    hh = np.vstack([h.real, h.imag]).T                                  # (n, 2k)
    p = rs @ hh                                                         # (2M, 2k)
    k = h.shape[0]
    return (p[:m, :k] - p[m:, k:]) + 1j * (p[:m, k:] + p[m:, :k])


def _odd_fast_len(n: int) -> int:
    """Smallest odd 3-5-7-smooth length >= n (odd: the DFT has no Nyquist bin)."""
    m = n if n % 2 else n + 1
    while True:
        k = m
        for p in (3, 5, 7):
            while k % p == 0:
                k //= p
        if k == 1:
            return m
        m += 2


@dataclass(frozen=True)
class Gate:
    """Search window: centre and half-widths in (tau [s], nu [Hz], u_x, u_y).

    ``None`` half-widths search the whole window the waveform covers."""

    tau: float = 0.0
    nu: float = 0.0
    ux: float = 0.0
    uy: float = 0.0
    h_tau: float | None = None
    h_nu: float | None = None
    h_ux: float | None = None
    h_uy: float | None = None


@dataclass
class Estimate:
    """Matched-filter output: estimates, normalised peak |chi|^2 / (sigma^2 M_r E), SNR."""

    tau: float
    nu: float
    ux: float
    uy: float
    peak: float
    snr: float
    threshold: float
    detected: bool


class EchoWaveform:
    """One CPI of the AN echo on the receive UPA and its matched filter.

    Parameters
    ----------
    n : CPI length in samples (G_MF).  bandwidth_hz : B (sample rate).  rx_array : (Mx, My).
    max_delay_s : delay window [0, max_delay_s].  max_doppler_hz : Doppler window +-.
    """

    def __init__(self, n: int, bandwidth_hz: float, rx_array, max_delay_s: float,
                 max_doppler_hz: float):
        self.n = int(n)
        self.bw = float(bandwidth_hz)
        self.mx, self.my = (int(v) for v in rx_array)
        self.m_r = self.mx * self.my
        self.max_lag = int(math.ceil(max_delay_s * self.bw)) + 1
        self.m_per = _odd_fast_len(self.n + self.max_lag + 2)
        self.t = (np.arange(self.n) - (self.n - 1) / 2.0) / self.bw      # [s], CPI centre 0
        self.s = self.t * self.bw / self.n                                # [T]
        fi = np.fft.fftfreq(self.m_per)                                   # cycles / sample
        self.f = fi
        mx_i, my_i = element_indices(self.mx, self.my)
        self.em = np.stack([mx_i - mx_i.mean(), my_i - my_i.mean()])      # centred elements
        self.t_cpi = self.n / self.bw
        dnu = 1.0 / (DOPPLER_OVERSAMPLE * self.t_cpi)
        j = int(math.ceil(max_doppler_hz / dnu)) + 1
        self.nu_grid = dnu * np.arange(-j, j + 1)
        self.max_doppler = float(max_doppler_hz)
        self.block = max(1, min(self.n, int(BLOCK_PHASE * self.bw / max(max_doppler_hz, 1.0))))
        self.n_blocks = int(math.ceil(self.n / self.block))
        self.q_blk = sfft.next_fast_len(self.block + self.max_lag, real=False)
        self.kx, self.ky = ANGLE_OVERSAMPLE * self.mx, ANGLE_OVERSAMPLE * self.my
        # FFT bin k <-> u = 2 k / K in [-1, 1) (half-wavelength spacing: u and u + 2 alias)
        self.ux_grid = 2.0 * np.fft.fftfreq(self.kx)
        self.uy_grid = 2.0 * np.fft.fftfreq(self.ky)

    # ------------------------------------------------------------------ transmitter
    def an_spectrum(self, rng: np.random.Generator) -> np.ndarray:
        """DFT of one period of unit-power AN symbols a_i ~ CN(0, 1) (flat spectrum)."""
        a = (rng.standard_normal(self.m_per) + 1j * rng.standard_normal(self.m_per)) / math.sqrt(2)
        return sfft.fft(a)

    def delayed(self, spec: np.ndarray, tau: float, derivs: int = 0) -> np.ndarray:
        """x(k/B - tau), k = 0..n-1, and its first ``derivs`` derivatives in tau*B."""
        ph = spec * np.exp(-2j * np.pi * self.f * tau * self.bw)
        rows = [ph]
        for _ in range(derivs):
            rows.append(rows[-1] * (-2j * np.pi * self.f))
        return sfft.ifft(np.stack(rows), axis=-1)[:, :self.n]

    def echo(self, spec, h_rw, tau: float, nu: float, sigma2: float,
             rng: np.random.Generator) -> np.ndarray:
        """r (M_r, n) of eq. (5): e^{j2 pi nu t} (H^r_be w_e) x(t - tau) + v, v ~ CN(0, sigma2)."""
        x = self.delayed(spec, tau)[0] * np.exp(2j * np.pi * nu * self.t)
        noise = rng.standard_normal((2, self.m_r, self.n))
        return (np.outer(np.asarray(h_rw, complex), x)
                + math.sqrt(sigma2 / 2.0) * (noise[0] + 1j * noise[1]))

    # ------------------------------------------------------------------ matched filter
    def _grid_masks(self, gate: Gate):
        lags = np.arange(self.max_lag + 1) / self.bw
        m_tau = np.ones(lags.size, bool) if gate.h_tau is None else \
            np.abs(lags - gate.tau) <= gate.h_tau
        m_nu = np.ones(self.nu_grid.size, bool) if gate.h_nu is None else \
            np.abs(self.nu_grid - gate.nu) <= gate.h_nu
        m_ux = np.ones(self.kx, bool) if gate.h_ux is None else \
            np.abs(self.ux_grid - gate.ux) <= gate.h_ux
        m_uy = np.ones(self.ky, bool) if gate.h_uy is None else \
            np.abs(self.uy_grid - gate.uy) <= gate.h_uy
        # never an empty gate: keep the cell nearest to its centre
        for m, grid, c in ((m_tau, lags, gate.tau), (m_nu, self.nu_grid, gate.nu),
                           (m_ux, self.ux_grid, gate.ux), (m_uy, self.uy_grid, gate.uy)):
            if not m.any():
                m[int(np.argmin(np.abs(grid - c)))] = True
        vis = (self.ux_grid[:, None] ** 2 + self.uy_grid[None, :] ** 2) <= 1.0
        return m_tau, m_nu, m_ux, m_uy, vis

    def _box(self, gate: Gate):
        """The gate as a box in p = (tau B, nu T, u_x, u_y), within the search window."""
        lo = np.array([0.0, self.nu_grid[0] * self.t_cpi, -1.0, -1.0])
        hi = np.array([float(self.max_lag), self.nu_grid[-1] * self.t_cpi, 1.0, 1.0])
        c = np.array([gate.tau * self.bw, gate.nu * self.t_cpi, gate.ux, gate.uy])
        for i, (h, unit) in enumerate(((gate.h_tau, self.bw), (gate.h_nu, self.t_cpi),
                                       (gate.h_ux, 1.0), (gate.h_uy, 1.0))):
            if h is not None:
                lo[i] = max(lo[i], c[i] - h * unit)
                hi[i] = min(hi[i], c[i] + h * unit)
                if lo[i] > hi[i]:
                    lo[i] = hi[i] = min(max(c[i], lo[i]), hi[i])
        return lo, hi

    def n_cells(self, gate: Gate) -> int:
        """Grid cells (Doppler x beams x lags) the gate searches: the detection test's
        union bound, P_fa <= n_cells exp(-threshold)."""
        m_tau, m_nu, m_ux, m_uy, vis = self._grid_masks(gate)
        return int(m_tau.sum() * m_nu.sum() * (vis & m_ux[:, None] & m_uy[None, :]).sum())

    def range_doppler_beam(self, r, spec, gate: Gate):
        """|chi|^2 on the grid (Doppler, u_x, u_y, lag) within the gate (others -inf).

        Decimated (batch) processing with the full coherent gain: the CPI is cut into
        blocks of ``block`` samples; per block and antenna the correlation over all lags
        is one FFT pair of length ``q_blk`` (linear, the reference reaching back max_lag
        samples); the Doppler hypotheses are a DFT over the block sums (slow time).
        Within a block the Doppler phase turns by at most BLOCK_PHASE cycles, which the
        grid ignores (<= 0.06 dB loss); the refinement uses the exact chi."""
        m_tau, m_nu, m_ux, m_uy, vis = self._grid_masks(gate)
        nus = self.nu_grid[m_nu]
        L, P, nb = self.max_lag, self.block, self.n_blocks
        rb = np.zeros((self.m_r, nb * P), complex)
        rb[:, :self.n] = r
        R = sfft.fft(rb.reshape(self.m_r, nb, P), n=self.q_blk, axis=-1)
        x = sfft.ifft(spec)
        idx = (P * np.arange(nb)[:, None] - L + np.arange(P + L)[None, :]) % self.m_per
        ref = sfft.fft(x[idx], n=self.q_blk, axis=-1)                     # (nb, q)
        # corr[j] = sum_i conj(r[i]) ref[i + j]; lag = L - j; chi wants sum r conj(x)
        cj = sfft.ifft(np.conj(R) * ref[None], axis=-1)[..., :L + 1]
        lag_idx = np.flatnonzero(m_tau)
        c = np.conj(cj[..., L - lag_idx])                                 # (M_r, nb, nl)
        tb = (P * np.arange(nb) + (P - 1) / 2.0 - (self.n - 1) / 2.0) / self.bw
        D = np.exp(-2j * np.pi * nus[:, None] * tb[None, :])              # (nd, nb)
        y = np.einsum("jb,mbl->jml", D, c)
        y = y.reshape(len(nus), self.mx, self.my, len(lag_idx))
        # beam: sum_m conj(a_m(u)) y_m, a_m = exp(j pi (m_x u_x + m_y u_y)) -> forward FFT
        b = sfft.fft2(y, s=(self.kx, self.ky), axes=(1, 2))
        p = b.real ** 2 + b.imag ** 2
        ang = vis & m_ux[:, None] & m_uy[None, :]
        p[:, ~ang, :] = -np.inf
        return p, np.flatnonzero(m_nu), lag_idx

    def _terms(self, r, spec, p):
        """chi and its first and second derivatives in p = (tau B, nu T, u_x, u_y)."""
        tb, nt, ux, uy = p
        x = self.delayed(spec, tb / self.bw, derivs=2)                   # (3, n)
        g0, g1, g2 = np.conj(x)
        e = np.exp(-2j * np.pi * nt * self.s)
        ds = -2j * np.pi * self.s
        pm = -1j * np.pi * self.em                                        # (2, M_r)
        alpha = np.exp(pm[0] * ux + pm[1] * uy)
        A = np.stack([alpha, pm[0] * alpha, pm[1] * alpha, pm[0] ** 2 * alpha,
                      pm[0] * pm[1] * alpha, pm[1] ** 2 * alpha])
        eg0 = e * g0
        H = np.stack([eg0, ds * eg0, e * g1, ds * ds * eg0, ds * e * g1, e * g2])
        C = A @ _rdot(r, H)                   # (6 angle, 6 time) derivative products
        chi = C[0, 0]
        d1 = np.array([C[0, 2], C[0, 1], C[1, 0], C[2, 0]])
        d2 = np.array([[C[0, 5], C[0, 4], C[1, 2], C[2, 2]],
                       [C[0, 4], C[0, 3], C[1, 1], C[2, 1]],
                       [C[1, 2], C[1, 1], C[3, 0], C[4, 0]],
                       [C[2, 2], C[2, 1], C[4, 0], C[5, 0]]])
        return chi, d1, d2, float(np.sum(np.abs(g0) ** 2))

    def refine(self, r, spec, p0, step_max, noise: float, lo=None, hi=None):
        """Newton ascent of |chi(p)|^2 from p0, safeguarded (ascent direction from the
        Hessian's absolute eigenvalues, a step cap, halving until |chi|^2 grows).

        The search stays in the box [lo, hi] (the gate): each step is projected on it.
        Stops when every step is below NEWTON_TOL of the Cramer-Rao standard deviation
        at the current peak SNR (``noise`` = sigma^2 M_r).  Returns p, |chi(p)|^2 and
        E = sum |x(k/B - tau)|^2 at p."""
        p = np.asarray(p0, float).copy()
        cur = self._terms(r, spec, p)
        crb_unit = np.sqrt([3.0 / (2.0 * math.pi ** 2), 6.0 / (4.0 * math.pi ** 2),
                            6.0 / (math.pi ** 2 * max(self.mx ** 2 - 1.0, 1.0)),
                            6.0 / (math.pi ** 2 * max(self.my ** 2 - 1.0, 1.0))])
        for _ in range(NEWTON_ITERATIONS):
            chi, d1, d2, _ = cur
            g = 2.0 * np.real(np.conj(chi) * d1)
            Hs = 2.0 * np.real(np.conj(d1)[:, None] * d1[None, :] + np.conj(chi) * d2)
            lam, U = np.linalg.eigh(0.5 * (Hs + Hs.T))
            lam = -np.maximum(np.abs(lam), 1e-12 * max(np.abs(lam).max(), 1e-300))
            step = -(U / lam) @ (U.T @ g)
            scale = np.max(np.abs(step) / step_max)
            if scale > 1.0:
                step /= scale
            if lo is not None:
                step = np.clip(p + step, lo, hi) - p
            for _ in range(6):
                new = self._terms(r, spec, p + step)
                if abs(new[0]) >= abs(chi):
                    break
                step *= 0.5
            else:
                break
            p, cur = p + step, new
            snr = max(abs(cur[0]) ** 2 / (noise * cur[3]) - 1.0, 1.0)
            if np.all(np.abs(step) < NEWTON_TOL * crb_unit / math.sqrt(snr)):
                break
        return p, float(abs(cur[0]) ** 2), cur[3]

    def estimate(self, r, spec, gate: Gate | None = None, pfa: float = 1e-3) -> Estimate:
        """Matched-filter estimates of (tau, nu, u_x, u_y), the peak's SNR and detection."""
        gate = gate or Gate()
        p_grid, nu_idx, lag_idx = self.range_doppler_beam(r, spec, gate)
        i_d, i_x, i_y, i_l = np.unravel_index(int(np.argmax(p_grid)), p_grid.shape)

        def parab(vals):
            ym, y0, yp = vals
            if not (np.isfinite(ym) and np.isfinite(yp)):
                return 0.0
            den = ym - 2.0 * y0 + yp
            return 0.0 if den >= 0 else float(np.clip(0.5 * (ym - yp) / den, -0.5, 0.5))

        def nb(axis_len, i, get):
            return [get((i - 1) % axis_len) if axis_len > 1 else -np.inf, get(i),
                    get((i + 1) % axis_len) if axis_len > 1 else -np.inf]

        nd, nl = p_grid.shape[0], p_grid.shape[3]
        vd = [p_grid[i_d - 1, i_x, i_y, i_l] if i_d > 0 else -np.inf, p_grid[i_d, i_x, i_y, i_l],
              p_grid[i_d + 1, i_x, i_y, i_l] if i_d + 1 < nd else -np.inf]
        vl = [p_grid[i_d, i_x, i_y, i_l - 1] if i_l > 0 else -np.inf, p_grid[i_d, i_x, i_y, i_l],
              p_grid[i_d, i_x, i_y, i_l + 1] if i_l + 1 < nl else -np.inf]
        vx = nb(self.kx, i_x, lambda k: p_grid[i_d, k, i_y, i_l])
        vy = nb(self.ky, i_y, lambda k: p_grid[i_d, i_x, k, i_l])
        dnu = self.nu_grid[1] - self.nu_grid[0]
        tau0 = (lag_idx[i_l] + (parab(vl) if nl > 1 else 0.0)) / self.bw
        nu0 = self.nu_grid[nu_idx[i_d]] + (parab(vd) if nd > 1 else 0.0) * dnu
        ux0 = self.ux_grid[i_x] + parab(vx) * 2.0 / self.kx
        uy0 = self.uy_grid[i_y] + parab(vy) * 2.0 / self.ky
        p0 = np.array([tau0 * self.bw, nu0 * self.t_cpi, ux0, uy0])
        step_max = np.array([0.5, 0.5, 1.0 / self.mx, 1.0 / self.my])
        sigma2_hat = float(np.mean(r.real ** 2 + r.imag ** 2))
        lo, hi = self._box(gate)
        p, fpk, energy = self.refine(np.vstack([r.real, r.imag]), spec, np.clip(p0, lo, hi),
                                     step_max, sigma2_hat * self.m_r, lo, hi)
        peak = fpk / (sigma2_hat * self.m_r * energy)
        # detection on the grid peak (normalised like ``peak``): a union bound over the
        # cells searched keeps the false-alarm probability below pfa
        grid_peak = float(p_grid[i_d, i_x, i_y, i_l]) / (sigma2_hat * self.m_r * self.n)
        threshold = math.log(self.n_cells(gate) / pfa) if pfa < 1.0 else -math.inf
        return Estimate(tau=p[0] / self.bw, nu=p[1] / self.t_cpi, ux=float(p[2]), uy=float(p[3]),
                        peak=float(peak), snr=max(float(peak) - 1.0, 1e-12),
                        threshold=threshold, detected=bool(grid_peak >= threshold))


def beta_from_estimate(est: Estimate, up: bool) -> np.ndarray:
    """beta_e[n] = [tau, nu, sin theta, cos theta, sin phi] from (tau, nu, u_x, u_y).

    cos phi = |u| (clipped to 1), sin theta = u_x / |u|, cos theta = u_y / |u|; the
    horizontal UPA cannot tell up from down, so the sign of sin phi is ``up``'s."""
    rho = math.hypot(est.ux, est.uy)
    c = min(rho, 1.0)
    sphi = math.sqrt(max(0.0, 1.0 - c * c)) * (1.0 if up else -1.0)
    if rho > 0:
        st, ct = est.ux / rho, est.uy / rho
    else:
        st, ct = 0.0, 1.0
    return np.array([est.tau, est.nu, st, ct, sphi])


def direction_cosine_crb(m: int, snr) -> np.ndarray:
    """CRB of one direction cosine of an M-element lambda/2 axis: 6 / (pi^2 (M^2 - 1) SNR)."""
    return 6.0 / (math.pi ** 2 * (m * m - 1.0) * np.asarray(snr, float))


def angle_crb(theta: float, phi: float, var_u) -> dict:
    """Geometry-dependent bounds of the horizontal UPA from var(u) (isotropic in u):
    var(theta) = var_u / cos^2 phi, var(sin phi) = var_u cos^2 phi / sin^2 phi."""
    del theta
    c, s = math.cos(phi), math.sin(phi)
    var_u = np.asarray(var_u, float)
    return {"theta": var_u / c ** 2, "sin_phi": var_u * c * c / max(s * s, 1e-300)}




def estimation_trials(wf: EchoWaveform, snr: float, n_pairs: int, rng: np.random.Generator, *,
                      tau: float, nu: float, theta: float, phi: float,
                      gate: Gate | None = None, pfa: float = 1e-3) -> dict:
    """Monte-Carlo of the matched filter at a fixed target and MF output SNR.

    Trials come in antithetic pairs (one AN sequence, noise v and -v): each trial is a
    correct draw, and the pair mean cancels the first-order error, so the bias is
    measured far more precisely than by independent trials.  ``gate=None`` searches
    the whole window.  The echo amplitude gives SNR = |b|^2 M_r n / sigma^2 = ``snr``
    (eq. 7 with E = n).

    Returns arrays (2 n_pairs,): errors of tau [s], nu [Hz], u_x, u_y, theta [rad],
    sin phi, the measured SNR and the detection flags.
    """
    from .array import upa_steering
    ux, uy = (float(v) for v in direction_cosines(theta, phi))
    a = upa_steering(theta, phi, wf.mx, wf.my)
    amp = math.sqrt(snr / (wf.m_r * wf.n))
    out = {k: [] for k in ("tau", "nu", "ux", "uy", "theta", "sin_phi", "snr", "detected")}
    for _ in range(n_pairs):
        spec = wf.an_spectrum(rng)
        x = wf.delayed(spec, tau)[0] * np.exp(2j * np.pi * nu * wf.t)
        sig = np.outer(amp * a, x)
        noise = rng.standard_normal((2, wf.m_r, wf.n))
        v = math.sqrt(0.5) * (noise[0] + 1j * noise[1])
        for sgn in (1.0, -1.0):
            est = wf.estimate(sig + sgn * v, spec, gate, pfa)
            b = beta_from_estimate(est, up=phi >= 0)
            out["tau"].append(est.tau - tau)
            out["nu"].append(est.nu - nu)
            out["ux"].append(est.ux - ux)
            out["uy"].append(est.uy - uy)
            out["theta"].append(math.remainder(math.atan2(b[2], b[3]) - theta, 2 * math.pi))
            out["sin_phi"].append(b[4] - math.sin(phi))
            out["snr"].append(est.snr)
            out["detected"].append(est.detected)
    return {k: np.asarray(v) for k, v in out.items()}
