# Li et al. 2017 Section II-E's calibration run on the simulated human (the defaults of
# exo_drake.experiments.stiffness_calibration.CalibrationScenario). Unknown keys are rejected.
posture_rad: [0.5, 1.2]           # shoulder, elbow: the exoskeleton is locked here
forces_N: [4.0, 8.0, 12.0, 16.0]  # Section II-E
directions: [+x, -x, +z, -z]      # the arm's plane (the paper's +-X, +-Y, +-Z for a spatial arm)
repetitions: 3
cocontraction: [0.05, 0.2]        # each trial's co-contraction, drawn uniformly
trial_s: 2.0
force_noise_N: 0.2                # handle force/torque sensor noise (standard deviation)
seed: 0
