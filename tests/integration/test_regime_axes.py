"""The regime study's axes: sigma_b^2 is no separate axis from ``sensing.paper_scale``.

The measurement variance is c_i / SNR (eq. 9) and the eq. (7) SNR is inversely
proportional to sigma_b^2, so c_i sigma_b^2 is all that sensing depends on: +10 dB of
sigma_b^2 with paper_scale / 10 must give the run of the paper_scale it started from,
with every SNR 10 dB lower.  The slot loop runs on the recorded intercept flight through
its first served slots.
"""

from __future__ import annotations

import numpy as np

from isjc_cosim.engine.sources import read_source
from isjc_cosim.cosim import simulate
from isjc_cosim.resources import RECORDED_DIR
from isjc_cosim.scenario import Scenario

from tests.tolerances import AXES_POWER_RTOL, AXES_TRACK_RTOL

#: the two runs see the same problem scaled differently: the tracker's columns and the
#: allocation's powers agree to the measured spread of tests/tolerances.py, which keeps
#: any change of a formula or a draw (it moves these columns by O(1)) visible
TRACK = ("est_x", "est_y", "est_z", "est_vx", "est_vy", "est_vz", "pred_mse", "post_mse",
         "sq_err", "nees", "sigma_h2")
POWER = ("p_info_w", "p_an_w", "an_c4_w", "an_jam_w", "max_true_leakage")


def test_sigma_b_and_paper_scale_are_one_axis():
    base = Scenario()
    a_sc = base.replace(**{"sensing.paper_scale": 2e-5})
    b_sc = base.replace(**{"sensing.paper_scale": 2e-6,
                           "system.sigma_b_dbm": base.system.sigma_b_dbm + 10.0})
    track = read_source(RECORDED_DIR / "paper_intercept.tlog", base)
    a, _ = simulate(a_sc, track, n_slots=20)
    b, _ = simulate(b_sc, track, n_slots=20)
    assert a["n_scheduled"].max() > 0                      # the allocator decided slots
    for col in ("n_scheduled", "scheduled", "status", "inside_bound", "c4_binds"):
        assert a[col].equals(b[col]), col
    for cols, rtol in ((TRACK, AXES_TRACK_RTOL), (POWER, AXES_POWER_RTOL)):
        for col in cols:
            assert np.allclose(a[col], b[col], rtol=rtol, atol=0.0, equal_nan=True), col
    # SNRs 10 dB lower, C4's required SNR 10 times lower
    assert np.allclose(a["sensing_snr_db"] - b["sensing_snr_db"], 10.0, atol=1e-3)
    served = a["s_min"].notna().to_numpy()
    assert served.any() and np.array_equal(served, b["s_min"].notna().to_numpy())
    assert np.allclose(a["s_min"][served] / b["s_min"][served], 10.0, rtol=AXES_TRACK_RTOL)
