# Robustness of Li et al. 2017's Section V loop. Distributions are Drake's schema types.
parameters:
  mass_scale_shoulder: !Uniform {min: 0.8, max: 1.2}
  mass_scale_elbow: !Uniform {min: 0.8, max: 1.2}
  inertia_scale_shoulder: !Uniform {min: 0.8, max: 1.2}
  inertia_scale_elbow: !Uniform {min: 0.8, max: 1.2}
  deadzone_left_shoulder_Nm: !Uniform {min: -0.7, max: -0.3}
  deadzone_right_shoulder_Nm: !Uniform {min: 0.3, max: 0.7}
  deadzone_left_elbow_Nm: !Uniform {min: -0.5, max: -0.1}
  deadzone_right_elbow_Nm: !Uniform {min: 0.1, max: 0.5}
  disturbance_amplitude_Nm: !Uniform {min: 0.0, max: 1.5}
  semg_electrode_noise_mv: !Uniform {min: 0.005, max: 0.05}
  mvc_error_BILH: !Gaussian {mean: 0.0, stddev: 0.1}
  mvc_error_TRIM: !Gaussian {mean: 0.0, stddev: 0.1}
  mvc_error_PMJC: !Gaussian {mean: 0.0, stddev: 0.1}
  mvc_error_DELS: !Gaussian {mean: 0.0, stddev: 0.1}
fault_probability: 0.5
fault_kinds: [electrode_dropout, electrode_saturation, sensor_noise, sensor_freeze, actuator_loss]
fault_onset_s: !Uniform {min: 2.0, max: 15.0}
fault_magnitude:
  electrode_saturation: !Uniform {min: 0.05, max: 0.3}     # clip level, mV
  sensor_noise: !Uniform {min: 0.002, max: 0.02}           # rad
  actuator_loss: !Uniform {min: 0.2, max: 0.8}             # fraction of torque lost
fault_bias: !Uniform {min: -0.02, max: 0.02}               # rad, with sensor_noise
