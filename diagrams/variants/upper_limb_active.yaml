# The human acts: a muscle-driven human arm cuffed to the exoskeleton; its own excitations make
# the sEMG the controller reads; the task oscillates about an elbow posture of 1 rad so that
# q_d = 0.5 sin t stays inside the elbow's range [0, 2.4] rad (the printed q_d reaches -0.5 rad).
# The reference model receives K_J = J^T K_P J (eq 18) from the calibrated estimator (16), as the
# paper's control law does; stiffness_source: eq11 gives K_l of eq (11) instead.
human_model: active
desired_offset_rad: [0.0, 1.0]
stiffness_source: eq18
