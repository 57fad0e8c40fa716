# Eq (19) as printed: the human is added mass on the exoskeleton's links and the sEMG is an
# open-loop recording; q_d = 0.5 sin t about the hanging posture, as Section V prints it.
human_model: eq19
desired_offset_rad: [0.0, 0.0]
