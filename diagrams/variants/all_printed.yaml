# Every reading as printed at once (eta, F_r sign, robust term) with the smaller root for Lambda.
reference: {eta_form: printed, virtual_torque_sign: 1.0, lambda_root: smaller}
controller: {robust_form: printed}
