"""The physical layer of the slot (paper Sec. 2): the arrays, the channels and rates
(eqs. 1-7), and the waveform-level echo with its matched filter."""
