"""The I-UAV side: array, channels, sensing, tracking and allocation (paper Sec. 2-4).

Nothing in this package imports JSBSim; the E-UAV's truth arrives as MAVLink
(:mod:`isjc_cosim.mavlink`) and is used only to synthesise measurements and to score.
"""
