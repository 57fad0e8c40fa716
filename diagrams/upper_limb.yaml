# Li et al. 2017 Section V: the defaults of exo_drake.experiments.upper_limb.UpperLimbScenario, written out.
# Any field of UpperLimbScenario (and its nested parameter sets) may be set here; unknown keys and
# wrong types are rejected with a message naming the key.
duration_s: 20.0
human_model: active              # eq19: the human as added mass (eq 19 as printed)
desired_offset_rad: [0.0, 1.0]    # q_d = offset + 0.5 sin t: inside the elbow's range
stiffness_source: eq18            # K_J = J^T K_P J of eq (18); eq11: K_l
eq11_coefficients: identified     # alpha_l, beta_l fitted to the simulated truth
desired_amplitude_rad: 0.5        # q_d = 0.5 sin(t) on both joints
desired_frequency_rad_s: 1.0
disturbance_amplitude_Nm: 0.5
reference:
  M_r: [[0.47, 0.0], [0.0, 0.50]]
  lambda_root: larger             # printed: not stated (the other root: smaller)
  eta_form: tracking              # printed: printed
  virtual_torque_sign: -1.0       # printed: 1.0
controller:
  K2: [2.514, 2.54]
  gamma: [0.001, 0.001]
  gamma_tau: [0.001, 0.001]
  theta: [0.2, 0.2]
  theta_tau: [0.1, 0.1]
  f_bar: [2.0, 2.0]
  robust_form: signed             # printed: printed
observer:
  epsilon: 0.015
  lambda_bar: [2.25, 2.25]
deadzone:
  b_left: [-0.5, -0.3]
  b_right: [0.5, 0.3]
