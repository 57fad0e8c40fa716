# Section V with Lambda the smaller root of s^2 - C_m s + K_m (the paper does not say which).
reference: {lambda_root: smaller}
