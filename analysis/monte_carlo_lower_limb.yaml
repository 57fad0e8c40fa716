# Robustness of Zhang et al. 2022's RBF-FVI loop (choose another with controller:).
controller: rbf_fvi
parameters:
  plant_mass_scale_hip: !Uniform {min: 0.85, max: 1.15}
  plant_mass_scale_knee: !Uniform {min: 0.85, max: 1.15}
  model_mass_scale_hip: !Uniform {min: 0.7, max: 1.0}
  model_mass_scale_knee: !Uniform {min: 0.7, max: 1.0}
  friction_hip_Nms: !Uniform {min: 0.0, max: 2.0}
  friction_knee_Nms: !Uniform {min: 0.0, max: 1.0}
  disturbance_amplitude_Nm: !Uniform {min: 0.0, max: 3.0}
  k_imp: !Uniform {min: 12.0, max: 22.0}
  strength: !Uniform {min: 0.25, max: 0.75}
fault_probability: 0.5
fault_kinds: [sensor_noise, sensor_freeze, actuator_loss]
fault_onset_s: !Uniform {min: 0.5, max: 6.0}
fault_magnitude:
  sensor_noise: !Uniform {min: 0.002, max: 0.02}
  actuator_loss: !Uniform {min: 0.2, max: 0.8}
fault_bias: !Uniform {min: -0.02, max: 0.02}
