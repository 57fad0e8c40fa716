# A load cell in the straps reads the interaction torque instead of "sensor minus model".
sensor: {source: strap}
