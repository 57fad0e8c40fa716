# Hill-muscle parameters imported from OpenSim's arm26.osim (opensim-org/opensim-models 20a888b,
# Models/Arm26; CC BY 3.0, The OpenSim Development Team after Holzbaur et al. 2005) by
# exo_drake.human.osim_import. F_max, optimal fibre length, tendon slack length, pennation: copied
# from the model; eq (7) l_mt = b0 + b1 theta fitted by least squares to OpenSim's lengths
# (length_at_zero_m = b0, moment_arm_m = b1). Errors against OpenSim (lengths; moment arms, -b1
# against computeMomentArm), RMS (worst, worst in per cent of the mean):
#   BIClong = BIClong on r_shoulder_elev over [-0.600, 0.600] rad:
#     length 0.25 mm (1.04 mm, 0.2 %), moment arm 1.31 mm (4.92 mm, 24 %)
#   TRIlong = TRIlong on r_shoulder_elev over [-0.600, 0.600] rad:
#     length 0.35 mm (1.13 mm, 0.4 %), moment arm 3.11 mm (9.35 mm, 27 %)
#   BRA = BRA on r_elbow_flex over [0.400, 1.600] rad:
#     length 0.63 mm (1.36 mm, 1.0 %), moment arm 3.67 mm (6.59 mm, 40 %)
#   TRImed = TRImed on r_elbow_flex over [0.400, 1.600] rad:
#     length 0.31 mm (0.61 mm, 0.3 %), moment arm 1.73 mm (2.58 mm, 12 %)
names: [BIClong, TRIlong, BRA, TRImed]
joint: [0, 0, 1, 1]
role: [agonist, antagonist, agonist, antagonist]
max_isometric_force_N: [624.3, 798.52, 987.26, 624.3]
optimal_fiber_length_m: [0.1157, 0.134, 0.0858, 0.1138]
pennation_at_optimal_rad: [0.0, 0.20943951, 0.0, 0.15707963]
tendon_slack_length_m: [0.2723, 0.143, 0.0535, 0.0908]
moment_arm_m: [-0.021270023693925433, 0.035904940703044355, -0.016306084086722097, 0.02160953472477744]
length_at_zero_m: [0.4246066933868777, 0.27787885135757945, 0.14915220470171947, 0.15540525238442018]
n_joints: 2
joint_range_rad: [-0.6, 1.6]
joint_ranges_rad:
- [-0.6, 0.6]
- [0.4, 1.6]
