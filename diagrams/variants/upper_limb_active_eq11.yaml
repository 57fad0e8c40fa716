# The active human with K_l of eq (11) (identified alpha, beta) reaching the reference model.
stiffness_source: eq11
