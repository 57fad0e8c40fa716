# The torque feedback's derivative as the raw backward difference of the interaction torque at
# 1 kHz instead of Simulink's PID block's filtered derivative (N = 100 rad/s, Backward Euler):
# the reading before issue 26 item 6 (exo_drake.control.variable_impedance, item 1).
controller: {tf_derivative: raw}
