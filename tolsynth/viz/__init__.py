"""Visualisation layer: plots (draw on an Axes) and the HTML report."""
