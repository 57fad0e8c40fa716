# Robustness of Li et al. 2017's Section V loop. Distributions are Drake's schema types; each
# parameter is a dotted field of UpperLimbScenario, drawn in the order listed here.
parameters:
  deadzone.b_left[1]: !Uniform {min: -0.5, max: -0.1}          # elbow, N m
  deadzone.b_left[0]: !Uniform {min: -0.7, max: -0.3}          # shoulder, N m
  deadzone.b_right[1]: !Uniform {min: 0.1, max: 0.5}
  deadzone.b_right[0]: !Uniform {min: 0.3, max: 0.7}
  disturbance_amplitude_Nm: !Uniform {min: 0.0, max: 1.5}
  inertia_scale[1]: !Uniform {min: 0.8, max: 1.2}              # elbow
  inertia_scale[0]: !Uniform {min: 0.8, max: 1.2}              # shoulder
  mass_scale[1]: !Uniform {min: 0.8, max: 1.2}
  mass_scale[0]: !Uniform {min: 0.8, max: 1.2}
  human.mvc_error[0]: !Gaussian {mean: 0.0, stddev: 0.1}       # BILH
  human.mvc_error[3]: !Gaussian {mean: 0.0, stddev: 0.1}       # DELS
  human.mvc_error[2]: !Gaussian {mean: 0.0, stddev: 0.1}       # PMJC
  human.mvc_error[1]: !Gaussian {mean: 0.0, stddev: 0.1}       # TRIM
  human.synthetic.electrode_noise_mv: !Uniform {min: 0.005, max: 0.05}
fault_probability: 0.5
fault_kinds: [electrode_dropout, electrode_saturation, sensor_noise, sensor_freeze, actuator_loss]
fault_onset_s: !Uniform {min: 2.0, max: 15.0}
fault_magnitude:
  electrode_saturation: !Uniform {min: 0.05, max: 0.3}     # clip level, mV
  sensor_noise: !Uniform {min: 0.002, max: 0.02}           # rad
  actuator_loss: !Uniform {min: 0.2, max: 0.8}             # fraction of torque lost
fault_bias: !Uniform {min: -0.02, max: 0.02}               # rad, with sensor_noise
