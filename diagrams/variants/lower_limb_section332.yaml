# The RBF training constants of Section 3.3.2 (eta = 0.8, alpha = 0.5) instead of Section 4.1's.
controller: {learning_rate: 0.8, momentum: 0.5}
