"""The I-UAV side (paper Sec. 2-4), laid out like the slot of Fig. 2:

- :mod:`~.interfaces`: the slot's value types (``Prediction``, ``Posterior``,
  ``Allocation``), the ``Tracker`` and ``Allocator`` protocols, and ``ChannelSide``,
  which derives a prediction's channel side from its state and covariance;
- :mod:`~.physics`: arrays, channels and rates, the waveform-level echo;
- :mod:`~.sensing`: the measurement model, C4's information maths, the radar sensor;
- :mod:`~.tracking`: motion models, one class per filter, the IMM, the oracles;
- :mod:`~.allocation`: problem (17), its solvers, scheduling, verification, scoring.

Nothing in this package imports JSBSim; the E-UAV's truth arrives as MAVLink
(:mod:`isjc_cosim.mavlink`) and is used only to synthesise measurements and to score.
"""
