# Section V with the robust term as printed in eq (45): + f_bar (a constant 2 N m push).
controller: {robust_form: printed}
