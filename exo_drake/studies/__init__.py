"""Studies on any diagram: stability, Monte Carlo robustness and their plots (top layer)."""
