"""E-UAV tracking (paper Sec. 3.3): motion models, one class per filter, the IMM over
filter objects, the analysis oracles, the calibrated uncertainty bound and the factory
that builds a scenario's tracker."""
