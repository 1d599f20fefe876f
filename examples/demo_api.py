# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # The demo through the Python API
#
# `tolsynth.solve` runs the same pipeline as `tolsynth solve` and returns a `Solution`:
# the summary, the typed results (ball, boxes, worst case) and their verdicts. Here the
# built-in demo problem is made small enough to run in seconds (3 flights of 10 min, a
# 100 m tolerance at 10 min, no plots or report), then a trade study
# scales its spec sheet by 0.5, 1 and 2. Nothing is written: without `out` the files stay
# in memory (`Solution.write(dir)` writes them).

# %%
import tolsynth

problem = (tolsynth.default_problem()
           .with_tolerance(radius_m=100.0, horizon_s=600.0)
           .with_flights(count=3, duration_s=600.0)
           .with_output(plots=False, report=False))
sol = tolsynth.solve(problem)
print(sol.message)

# %% [markdown]
# The largest ball of constant instrument errors (dimensionless κ-space radius) and the
# uniform box in navigation units, one row per parameter:

# %%
ball = sol.ball
print(f"ball radius: {ball.radius:.6g} (kappa)")
frame = sol.to_frame()
print(frame[["parameter", "nav_unit", "box_uniform_halfwidth_nav"]].head())

# %% [markdown]
# Every result has a verdict line, as the command line prints them:

# %%
for verdict in sol.verdicts:
    print(verdict.line())

# %% [markdown]
# A trade study: the worst error of the spec sheet scaled by k, as a ratio to the
# tolerance (the spec meets the tolerance when it is ≤ 1). The worst case is linear in the
# spec, so the ratio scales with k.

# %%
worst_ratio = {}
for k in (0.5, 1.0, 2.0):
    worst = tolsynth.solve(problem.with_spec(scale=k)).worst_case
    worst_ratio[k] = worst.max_ratio
    print(f"spec x{k:g}: worst-case ratio {worst.max_ratio:.4f}, "
          f"meets tolerance: {worst.meets_tolerance}")
