# A study of the user's loop (examples/user_loop.py): the adaptive controller's learning rate
# gamma (both joints), the deadzone's breakpoints and the user's PD gain, with sensor and
# actuator faults. Each parameter is a dotted field of UserLoopScenario, drawn in this order.
parameters:
  controller.gamma: !Uniform {min: 0.0005, max: 0.005}
  deadzone.b_left[0]: !Uniform {min: -0.7, max: -0.3}
  deadzone.b_right[0]: !Uniform {min: 0.3, max: 0.7}
  pd.kp[1]: !Gaussian {mean: 3.0, stddev: 0.5}
fault_probability: 0.3
fault_kinds: [sensor_noise, actuator_loss]
fault_onset_s: !Uniform {min: 0.2, max: 0.8}
fault_magnitude:
  sensor_noise: !Uniform {min: 0.002, max: 0.02}
  actuator_loss: !Uniform {min: 0.2, max: 0.8}
