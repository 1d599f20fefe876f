"""The certificate of a guaranteed-set result: what was proved and how well.

Every result of :mod:`tolsynth.synth.solve` carries one (``result.certificate``);
summary.json ``certificates`` holds :meth:`Certificate.to_dict`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Certificate", "certificate_sheet"]


def _f(x: Any) -> Any:
    """JSON-safe float (None for NaN/inf)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class Certificate:
    """What was proved and how well.

    :func:`tolsynth.synth.certify.certify` extends a stride-grid certificate to every epoch.

    Attributes
    ----------
    status : str
        Solver status of the last reduced problem.
    primal_objective, dual_objective : float or None
        Clarabel's objectives of that conic problem (minimisation form).
    duality_gap : float or None
        |p − d| / max(1, |p|) of those objectives.
    gap : float
        (upper − lower)/|upper| of the constraint-generation bounds in objective terms.
    max_violation : float
        Max over ALL epochs of (error/tolerance − 1) for the reported result, from the
        exact NumPy check.
    rounds : int
        Constraint-generation rounds run.
    active_epochs, active_cones : int
        Distinct epochs and cones of the last reduced problem.
    n_epochs : int
        Rows of the exact check (all epochs and blocks).
    guaranteed : bool
        True only if that full check passed and the linearisation holds at the result's
        extreme points (:mod:`tolsynth.synth.linearity`).
    timings : dict
        Wall times of the stages, in s.
    within_validity : bool or None
        The extreme points lie inside the linear model's validity limits.
    nonlinear_check : str
        'passed', 'failed' or 'not run': the extreme points flown through the nonlinear INS.
    nonlinear_ratio_max : float or None
        The INS's max error/tolerance there.
    linearisation_tolerance : float or None
        The linear model's measured accuracy the INS is allowed beyond the tolerance.
    epochs_covered : int or None
        The number of distinct epochs the exact check covered.
    stride_s : float or None
        The epoch grid it used, in s (None: every epoch up to the horizon).
    coverage : str
        A one-line description of those epochs.
    """

    status: str
    primal_objective: float | None = None
    dual_objective: float | None = None
    duality_gap: float | None = None
    gap: float = 0.0
    max_violation: float = 0.0
    rounds: int = 0
    active_epochs: int = 0
    active_cones: int = 0
    n_epochs: int = 0
    guaranteed: bool = False
    timings: dict = field(default_factory=dict)
    within_validity: bool | None = None
    nonlinear_check: str = "not run"
    nonlinear_ratio_max: float | None = None
    linearisation_tolerance: float | None = None
    epochs_covered: int | None = None
    stride_s: float | None = None
    coverage: str = ""

    def to_dict(self) -> dict:
        """The certificate as summary.json ``certificates`` holds it.

        Returns
        -------
        dict
            Every field, floats rounded for JSON (None for a missing value).
        """
        d = asdict(self)
        for k in ("primal_objective", "dual_objective", "duality_gap", "gap", "max_violation",
                  "nonlinear_ratio_max", "linearisation_tolerance", "stride_s"):
            d[k] = _f(d[k])
        d["timings"] = {k: _f(v) for k, v in self.timings.items()}
        return d


def certificate_sheet(results: dict) -> pd.DataFrame:
    """One row per problem: the certificate (status, gap, exact-check violation, …).

    Parameters
    ----------
    results : dict
        {problem name: result} of the pipeline (any :data:`tolsynth.synth.results.SolverResult`).

    Returns
    -------
    pandas.DataFrame
        A ``problem`` column and the fields of :meth:`Certificate.to_dict` but ``timings``
        (results without a certificate skipped).
    """
    import pandas as pd

    rows = []
    for name, r in results.items():
        c = getattr(r, "certificate", None)
        if c is None:
            continue
        d = c.to_dict()
        d.pop("timings", None)
        if "nonlinear_check" in d:      # what the raw value means, beside it
            from tolsynth.synth.linearity import NONLINEAR_LABEL, nonlinear_text

            words = {NONLINEAR_LABEL: nonlinear_text(d["nonlinear_check"])}
            k = list(d).index("nonlinear_check") + 1
            d = dict(list(d.items())[:k] + list(words.items()) + list(d.items())[k:])
        rows.append({"problem": str(name), **d})
    return pd.DataFrame(rows)
