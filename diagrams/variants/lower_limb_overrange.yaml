# Section 5.2's deliberate over-range test: the human asks for a larger hip range (its hip
# excursion about the mean amplified 1.6x, to ~51 deg of flexion) and a safety rule stops it.
human: {intent_scale: [1.6, 1.0]}
