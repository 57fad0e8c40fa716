"""The exoskeleton: limb plants, actuators, observers and the hardware safety rules (bottom layer,
beside ``human``)."""
