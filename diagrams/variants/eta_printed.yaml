# Section V with eta as printed in eq (24): eta = F_r + M_r q_d'' + C_r q_d' + K_r q_d, F_r = tau_joint.
reference: {eta_form: printed, virtual_torque_sign: 1.0}
