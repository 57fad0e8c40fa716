# Hill-muscle parameters of the four muscles of Li et al. 2017 (Section V), for exo_drake.human.muscle.
#
# Source of F_max, optimal fibre length, pennation at optimum and tendon slack length:
#   K. R. S. Holzbaur, W. M. Murray, S. L. Delp, "A model of the upper extremity for simulating
#   musculoskeletal surgery and analyzing neuromuscular control", Annals of Biomedical Engineering
#   33(6):829-840, 2005 (as distributed with OpenSim: BIClong and TRImed in arm26.osim, PECM1 and
#   DELT3 in the full upper-extremity model). PMJC = PECM1 (clavicular pectoralis major),
#   DELS = DELT3 (scapular / posterior deltoid).
#
# Geometry, eq (7) l_mt = b0 + b1 * theta: b1 is the moment arm (eq (8)), negative for a muscle
# that shortens when the joint flexes. |b1| are rounded mid-range moment arms of the same model
# (elbow flexion: BIClong ~36 mm, TRImed ~20 mm; shoulder flexion: PECM1 ~25 mm, DELT3 ~22 mm).
# b0 puts each fibre at its optimal length at theta = 0 (the posture of the calibration):
# b0 = tendon_slack + l_opt * cos(pennation_opt).
#
# joint: 0 = shoulder, 1 = elbow; role: agonist = flexor (positive joint direction).
names: [BILH, TRIM, PMJC, DELS]
joint: [1, 1, 0, 0]
role: [agonist, antagonist, agonist, antagonist]
max_isometric_force_N: [624.3, 624.3, 364.4, 259.9]
optimal_fiber_length_m: [0.1157, 0.1138, 0.1443, 0.1367]
pennation_at_optimal_rad: [0.0, 0.1571, 0.2967, 0.3142]
tendon_slack_length_m: [0.2723, 0.0908, 0.0028, 0.0385]
moment_arm_m: [-0.036, 0.020, -0.025, 0.022]
