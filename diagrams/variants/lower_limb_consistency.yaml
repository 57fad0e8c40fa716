# Section 4's scenario with the sensor-consistency rule (an addition beyond Section 5) switched on.
safety: {consistency_window_s: 0.05}
