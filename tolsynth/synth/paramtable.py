"""κ vectors of a result as per-parameter tables (κ, SI and navigation units) and short texts.

The columns carry their units: ``<prefix>_si`` in the SI unit of ``si_unit``,
``<prefix>_nav`` in ``nav_unit``, ``<prefix>_dimensionless`` = κ of paper eq. 3.1.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from tolsynth.synth.certificate import _f

if TYPE_CHECKING:
    from tolsynth.core.errormodel import ErrorModel

__all__ = ["SI_UNIT", "parameter_table"]


SI_UNIT = {"rate": "rad/s", "acceleration": "m/s^2", "ratio": "1", "angle": "rad",
           "rate_per_g": "rad/s/(m/s^2)"}


def parameter_table(model: ErrorModel, kappa: np.ndarray, prefix: str) -> pd.DataFrame:
    """One row per parameter: value in κ, SI and navigation units (column names carry units).

    Parameters
    ----------
    model : ErrorModel
        The m parameters (names, groups, scales D, units).
    kappa : ndarray, shape (m,)
        The values (m,) in κ (dimensionless, κ = D z).
    prefix : str
        Column-name prefix, e.g. 'halfwidth'.

    Returns
    -------
    pandas.DataFrame
        m rows; columns ``parameter``, ``group``, ``<prefix>_si`` (z = κ/D in the unit of
        ``si_unit``), ``si_unit``, ``<prefix>_nav`` (in ``nav_unit``: deg/h, µg, ppm,
        arcsec …), ``nav_unit`` and ``<prefix>_dimensionless`` (κ).
    """
    kappa = np.asarray(kappa, float)
    si = kappa / model.scale
    return pd.DataFrame({
        "parameter": list(model.names),
        "group": [p.group for p in model.params],
        f"{prefix}_si": si,
        "si_unit": [SI_UNIT[p.dimension] for p in model.params],
        f"{prefix}_nav": model.to_display(si),
        "nav_unit": [p.display_unit for p in model.params],
        f"{prefix}_dimensionless": kappa,
    })


def _g(x: Any) -> str:
    """A number in 4 significant digits ('nan' for None)."""
    return "nan" if x is None else f"{float(x):.4g}"


def _where(trajectory: Any, time_s: Any) -> str:
    """'binds at synthetic_000 t=3600 s' ('' when unknown)."""
    if not trajectory or time_s is None or not math.isfinite(float(time_s)):
        return ""
    return f"{trajectory} t={float(time_s):.0f} s"


def _values_text(result: Any, kappa: Any, what: str, shown: int = 4) -> str:
    """'21 half-widths: nu0_1=0.0104 deg/h, nu0_2=…, …' in navigation units (at most
    ``shown`` values; '' without a map set)."""
    ms = getattr(result, "mapset", None)
    if ms is None or kappa is None:
        return ""
    items = [f"{p.name}={v:.4g} {p.display_unit}"
             for p, v in zip(ms.model.params, result._nav(kappa), strict=True)]
    more = ", …" if len(items) > shown else ""
    return f"{len(items)} {what}: " + ", ".join(items[:shown]) + more


def _short_repr(name: str, head: list[str], tail: list[str]) -> str:
    """``Name(a=1, b=2, …; tail)`` wrapped to lines of ≤ 100 characters (≤ 5 lines)."""
    text = f"{name}(" + ", ".join(head) + ("; " + "; ".join(t for t in tail if t)
                                           if any(tail) else "") + ")"
    lines = textwrap.wrap(text, 100, subsequent_indent="    ", break_long_words=False)
    return "\n".join(lines[:5])


def _requirement_entry(v: dict) -> dict:
    """summary.json ``worst_case.requirements[kind]`` (JSON-safe, without the row index)."""
    out = {k: (_f(x) if isinstance(x, float) else x) for k, x in v.items() if k != "row"}
    out["drivers"] = [{"parameter": d["parameter"], "contribution": _f(d["contribution"]),
                       "share_percent": _f(d["share_percent"])} for d in v.get("drivers", [])]
    return out


class _KappaResult:
    """What every result has: the certificate's answer, and a parameter table of one κ
    vector (m,) in κ, SI and navigation units (:func:`parameter_table`); the plots are
    added by :mod:`tolsynth.synth.results`."""

    kind = "result"
    #: The result's table: (attribute holding its κ vector, column-name prefix).
    _table: tuple[str, str] = ("", "")

    def _si(self, kappa: Any) -> np.ndarray:
        """κ (m,) → SI units (m,)."""
        return np.asarray(kappa, float) / self.mapset.model.scale

    def _nav(self, kappa: Any) -> np.ndarray:
        """κ (m,) → navigation units (m,) (deg/h, µg, ppm, arcsec)."""
        return self.mapset.model.to_display(self._si(kappa))

    def _named(self, values: Any) -> dict[str, float | None]:
        """{parameter name: JSON-safe value} of a vector (m,) (summary.json entries)."""
        return {n: _f(v) for n, v in zip(self.mapset.model.names, values, strict=True)}

    def to_pandas(self) -> pd.DataFrame:
        """One row per parameter: the result's κ vector (``tangent``, ``halfwidth``,
        ``combination`` or ``extent``) in κ, SI and navigation units."""
        field_name, prefix = self._table
        return parameter_table(self.mapset.model, getattr(self, field_name), prefix)

    @property
    def guaranteed(self) -> bool:
        """The certificate's answer: the result holds on every epoch of every flight and
        for the nonlinear INS (:class:`Certificate` ``guaranteed``)."""
        cert = getattr(self, "certificate", None)
        return bool(cert is not None and cert.guaranteed)

    def to_excel(self, path: str | Path, sheet_name: str | None = None) -> Path:
        """Write :meth:`to_pandas` to an .xlsx file (one sheet)."""
        path = Path(path)
        self.to_pandas().to_excel(path, sheet_name=sheet_name or self.kind, index=False)
        return path
