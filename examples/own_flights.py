# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # Your own flights
#
# Generate a few flights of a mission profile, write them as trajectory CSV files into a
# temporary directory, point a problem (a TOML string) at them, solve, read the tables and
# look at the nonlinear-INS check of the result. Everything is written under a temporary
# directory that is removed at the end.

# %%
import tempfile
from pathlib import Path

import tolsynth
from tolsynth.sim.flights import generate_set, write_set
from tolsynth.sim.profiles import profile_names

print("profiles:", ", ".join(profile_names()))
flights = generate_set(2, seed=7, duration_s=600.0, profile="regional_turboprop")
print([f"{t.name}: {t.duration:.0f} s" for t in flights])

# %%
workdir = tempfile.TemporaryDirectory()
root = Path(workdir.name)
paths = write_set(flights, root / "flights")
(root / "problem.toml").write_text('''
title = "Two turboprop flights, 100 m at 10 min"
[trajectories]
files = ["flights/*.csv"]
[model]
parameters = "standard21"
alignment = "ground"
[tolerance]
kind = "circular"
radius_m = 100.0
horizon_s = 600.0
stride_s = 10.0
[ball]
[output]
plots = false
report = false
verify = true
''', encoding="utf-8")
problem = tolsynth.load_problem(root / "problem.toml")
sol = tolsynth.solve(problem, out=root / "out")
print(sol.message)

# %% [markdown]
# The ball result: its dimensionless radius, and the tangent point (the worst combination
# of small errors) per parameter in SI and navigation units:

# %%
ball = sol.ball
print(f"ball radius: {ball.radius:.6g} (kappa)")
print(ball.to_pandas()[["parameter", "nav_unit", "tangent_nav"]].head())

# %% [markdown]
# The certificate says whether the nonlinear strapdown INS, flown with the tangent-point
# errors, stays within the tolerance (ratio of its error to the linear model's):

# %%
cert = ball.certificate
print(f"nonlinear check: {cert.nonlinear_check}, ratio max {cert.nonlinear_ratio_max}")
print(f"guaranteed: {ball.guaranteed}")
print("files:", sorted(p.name for p in (root / "out").iterdir()))
workdir.cleanup()
