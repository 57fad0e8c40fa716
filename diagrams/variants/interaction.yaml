# Section V with eta = F_r = -tau_joint: the human's net muscle torque moves the reference.
reference: {eta_form: interaction}
