"""The human: sEMG, activation, Hill muscles, joint impedance, stiffness transfer, gait, the human
limbs and their motor control (bottom layer, beside ``robot``)."""
