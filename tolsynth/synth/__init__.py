"""Synthesis layer: requirements → constraint rows ‖G_k κ‖ ≤ 1, the zonotope, the
solvers (ball, box, worst case, ellipsoid), results and certificates, and the
linearisation check of every result's extreme points."""
