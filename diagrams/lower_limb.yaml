# Zhang et al. 2022 Section 4: the shared conditions of the four-controller comparison
# (the defaults of exo_drake.experiments.lower_limb.LowerLimbScenario). Unknown keys are rejected.
cycles: 2
cycle_s: 3.5                      # Section 5.2
speed: Free                       # Schwartz 2008: VerySlow, Slow, Free, Fast, VeryFast
human_model: active               # active | kinematic (theta_h = theta_d) | none (unloaded)
human:
  strength: 0.5                   # fraction of a healthy person's torque (patient)
  intent_scale: [1.0, 1.0]        # amplify the intended gait about its mean
  neural_delay_s: 0.02
straps:
  stiffness_Nm_per_rad: 17.0      # K_imp, eqs (7)-(8)
  damping_Nms_per_rad: 0.5
sensor:
  source: estimate                # joint torque sensor minus model (Section 3.3) | strap
  noise_Nm: 0.0
model_mass_scale: [0.8, 0.8]      # every controller's model: 20 % light
model_inertia_scale: [0.8, 0.8]
friction_Nms: [1.0, 0.5]          # unmodelled viscous friction in the plant
disturbance_amplitude_Nm: 1.0
controller:
  tf_kp: 1.5                      # Table II, torque feedback
  tf_ki: 0.0
  tf_kd: 3.0
  tf_derivative: filtered         # Simulink PID block's filtered derivative | raw (difference)
  tf_filter_N: 100.0              # the filter coefficient N (rad/s): Simulink's default
  imp_M: 2.0                      # Table II, impedance
  imp_B: 0.5
  imp_K: 100.0
  inner_bandwidth_hz: 3.0         # the even-handed tuning (lower_limb_tuning)
  fvi_M0: 2.0                     # Table II, FVI
  fvi_B0: 0.2
  fvi_K0: 100.0
  dM_max: 5.0
  dB_max: 0.5
  dK_max: 150.0
  learning_rate: 30.0             # Section 4.1 (Section 3.3.2: 0.8)
  momentum: 0.8                   # Section 4.1 (Section 3.3.2: 0.5)
