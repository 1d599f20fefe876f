"""Second-order part of the nonlinear INS response at the linear model's validity limits.

Each parameter of the 21-parameter model is set to ± its validity limit
(``ErrorModel.validity_caps``) and flown through the nonlinear INS on manoeuvring 1-h
flights (ground alignment, the error-free run of the same batch subtracted). The odd part
½(e(+z) − e(−z)) is the linear response, the even part ½(e(+z) + e(−z)) the second-order
one; printed per parameter as max circular errors and their ratio. Writes
``results/bench/validity_caps.json``.

    python benchmarks/validity_caps.py
"""

from __future__ import annotations

import numpy as np
from _results import write_json

from tolsynth.core.errormodel import ErrorModel, validity_kind
from tolsynth.sim import flights, ins


def main() -> None:
    model = ErrorModel.named("standard21")
    caps = model.validity_caps()
    m = model.m
    rows = []
    for seed, lat in [(2, 50.0), (3, 65.0)]:
        tr = flights.generate_flight(np.random.default_rng(seed), 3600.0, 1.0, lat_deg=lat,
                                     name=f"seed{seed}")
        z = np.concatenate([np.diag(caps), -np.diag(caps), np.zeros((1, m))])
        res = ins.fly(tr, model, z)
        pe = res.pos_err[:-1] - res.pos_err[-1:]
        odd = np.linalg.norm(0.5 * (pe[:m] - pe[m:]), axis=-1).max(axis=1)
        even = np.linalg.norm(0.5 * (pe[:m] + pe[m:]), axis=-1).max(axis=1)
        for p, cap, a, b in zip(model.params, caps, odd, even, strict=True):
            rows.append({"flight": tr.name, "parameter": p.name, "kind": validity_kind(p),
                         "cap_nav": float(p.to_display(cap)), "nav_unit": p.display_unit,
                         "linear_m": float(a), "second_order_m": float(b),
                         "ratio": float(b / a) if a > 0 else None})
            print(f"{tr.name} {p.name:10s} cap {p.to_display(cap):10.4g} {p.display_unit:7s} "
                  f"linear {a:11.1f} m  second order {b:9.2f} m  ratio {b / a:.2e}", flush=True)
    write_json("validity_caps", rows)


if __name__ == "__main__":
    main()
