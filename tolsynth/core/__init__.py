"""Core layer: Earth model, attitude, units, the instrument-error model, trajectories,
strapdown increments and the linear error maps (with the dimensionless scaling).
Imports nothing above it."""
