# Robustness of Zhang et al. 2022's RBF-FVI loop (another controller: --scenario
# lower_limb_impedance, lower_limb_fvi or lower_limb_torque_feedback). Each parameter is a dotted
# field of LowerLimbScenario, drawn in the order listed here.
parameters:
  disturbance_amplitude_Nm: !Uniform {min: 0.0, max: 3.0}
  friction_Nms[0]: !Uniform {min: 0.0, max: 2.0}              # hip
  friction_Nms[1]: !Uniform {min: 0.0, max: 1.0}              # knee
  straps.stiffness_Nm_per_rad: !Uniform {min: 12.0, max: 22.0}   # K_imp
  model_mass_scale[0]: !Uniform {min: 0.7, max: 1.0}
  model_mass_scale[1]: !Uniform {min: 0.7, max: 1.0}
  plant_mass_scale[0]: !Uniform {min: 0.85, max: 1.15}
  plant_mass_scale[1]: !Uniform {min: 0.85, max: 1.15}
  human.strength: !Uniform {min: 0.25, max: 0.75}
fault_probability: 0.5
fault_kinds: [sensor_noise, sensor_freeze, actuator_loss]
fault_onset_s: !Uniform {min: 0.5, max: 6.0}
fault_magnitude:
  sensor_noise: !Uniform {min: 0.002, max: 0.02}
  actuator_loss: !Uniform {min: 0.2, max: 0.8}
fault_bias: !Uniform {min: -0.02, max: 0.02}
