"""Input layer: ADS-B recordings → trajectories (other tools' exports next).
Imports only the core and the base modules (errors, outputs, limits)."""
