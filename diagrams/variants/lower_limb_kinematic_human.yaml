# The loop before the human acted: the leg's mass rides on the exoskeleton links, the "human" is
# the desired gait itself (theta_h = theta_d) and the controllers read K_imp (theta_d - theta).
human_model: kinematic
