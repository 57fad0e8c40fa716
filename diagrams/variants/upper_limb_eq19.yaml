# Eq (19) as printed, the loop before the human acted: the human is added mass on the
# exoskeleton's links, the sEMG is an open-loop recording and only reschedules the reference
# model; K_l of eq (11) with the illustrative alpha = 1, beta = 5; q_d = 0.5 sin t about the
# hanging posture, as Section V prints it (the elbow then reaches -0.5 rad).
human_model: eq19
desired_offset_rad: [0.0, 0.0]
stiffness_source: eq11
eq11_coefficients: illustrative
