# The default (written out): a muscle-driven human arm cuffed to the exoskeleton whose own
# excitations make the sEMG; q_d about an elbow posture of 1 rad; K_J of eq (18) from the
# calibrated estimator (16) reaches the reference model; eq (11)'s alpha, beta identified.
human_model: active
desired_offset_rad: [0.0, 1.0]
stiffness_source: eq18
eq11_coefficients: identified
