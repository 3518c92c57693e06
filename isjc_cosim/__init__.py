"""isjc-cosim: integrated sensing, jamming and communications (ISJC) co-simulation.

A hovering information UAV (I-UAV) serves ground users, jams an eavesdropping UAV
(E-UAV) with artificial noise and senses it from the AN echo (Wei, Liu, Ng, Schober,
ICASSP 2022).  JSBSim flies the E-UAV; MAVLink carries its ground truth to the
I-UAV side (tracker and allocator), which never imports JSBSim.
"""

__version__ = "0.1.0"
