# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # Will the next flight stay in tolerance?
#
# A tolerance computed from N flights is guaranteed on those N flights, at every epoch.
# The out-of-sample certificate (`[risk]`, scenario theory) bounds the share of *new*
# flights of the same kind that could leave the tolerance: at most ε, with confidence
# 1 − β. This example solves the ball and the uniform box on 40 short flights of a mission
# profile with `[risk]`, checks both certificates on 200 fresh flights of the same
# generator (another seed) with `validate`, and asks how many flights a smaller ε needs.
# Everything is written under a temporary directory that is removed at the end.

# %%
import tempfile
from pathlib import Path

import tolsynth
from tolsynth.app.validate import validate
from tolsynth.synth import scenario

BETA = 1e-6
workdir = tempfile.TemporaryDirectory()
root = Path(workdir.name)
(root / "problem.toml").write_text(f'''
title = "40 airliner flights of 10 min, 150 m at 10 min"
[trajectories]
synthetic = {{count = 40, seed = 11, duration_s = 600.0, dt_s = 1.0, profile = "airliner"}}
[model]
parameters = "standard21"
alignment = "ground"
[tolerance]
kind = "circular"
radius_m = 150.0
horizon_s = 600.0
stride_s = 10.0
[ball]
[box]
objective = ["uniform"]
[risk]
beta = {BETA}
[output]
plots = false
report = false
verify = false
''', encoding="utf-8")
sol = tolsynth.solve(root / "problem.toml", out=root / "out")
certificates = {name: sol.risk[name] for name in ("ball", "box_uniform")}
for name, r in certificates.items():
    print(f"{name}: epsilon {r['epsilon']:.4f} from {r['flights']} flights "
          f"({r['support_flights']} support flight(s), {r['method']})")

# %% [markdown]
# Both results have one decision variable (the ball's radius, the box's scale), so the
# a-priori bound of Campi & Garatti applies exactly: ε = 1 − β^(1/N). Now 200 flights the
# solve never saw, each checked exactly at every epoch:

# %%
report = validate(root / "out", [], synthetic={"count": 200, "seed": 12})
for name, r in report["results"].items():
    print(f"{name}: {r['violating_flights']} of {report['flights']} fresh flights leave the "
          f"tolerance (rate {r['rate']:.3f}, lower bound {r['rate_lower']:.4f} at 1 - beta); "
          + ("consistent with" if r["consistent"] else "CONTRADICTS") + " the certificate")

# %% [markdown]
# How many flights would make the promise ten times stronger (one support flight, as here)?

# %%
needed = {eps: scenario.flights_needed(eps, BETA, method="a_priori", d=1)
          for eps in (0.05, 0.01)}
for eps, n in needed.items():
    print(f"epsilon {eps}: {n} flights")
workdir.cleanup()
