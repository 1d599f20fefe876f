"""Simulation layer: synthetic manoeuvring flights and the nonlinear strapdown INS —
the reference the linear model is checked against; imports nothing it verifies
(no maps, no solvers)."""
