"""Echo sensing (paper Sec. 3.1-3.2, eq. 18): the measurement model beta = g(alpha) + v,
C4's information maths, and the truth-side radar sensor that draws beta_e[n]."""
