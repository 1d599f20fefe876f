"""Spec sheets in and out: a table ``parameter, value, unit`` (``.csv`` or ``.xlsx``), one
row per parameter or group, and the physical meaning of every term of the error model.

Reading (:func:`read_spec_sheet`) returns {parameter or group: ``"value unit"``} — the same
form as a TOML table ``spec = {nu0 = "0.01 deg/h", …}`` — and remembers the sheet row of
every entry, so that a problem parser can name file, row and column in a one-line error.
Writing (:func:`spec_rows`) gives the rows of a spec-sheet-shaped table of tolerances:
3 significant digits **rounded towards zero** (a guaranteed box stays guaranteed when each
half-width shrinks, so the sheet never promises more than was proved), in the display units
µg / ppm / arcsec / deg/h, grouped where the members of a group are equal.

Meaning of the terms (paper eq. 1.1; body axes 1 = x forward, 2 = y up,
3 = z right wing): Δf_z = Δf⁰ + Γ f'_z, so Γ_ij is the sensitivity of accelerometer i to
the specific force along axis j (i = j: scale-factor error); ν_z = ν⁰ + Θ ω'_z, so Θ_ij is
the sensitivity of gyro i to the angular rate about axis j (i = j: scale-factor error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from tolsynth.core import units
from tolsynth.core.errormodel import CATALOGUE, GROUPS, ErrorModel, Parameter
from tolsynth.errors import InputError

__all__ = ["SPEC_COLUMNS", "AXES", "meaning", "group_meaning", "SpecSheet", "read_spec_sheet",
           "round_down", "spec_rows", "UNIT_TEXT"]

#: The columns a spec sheet must have (others are ignored).
SPEC_COLUMNS = ("parameter", "value", "unit")
#: Body (instrument) axes of the paper: 1 = x forward, 2 = y up, 3 = z right wing.
AXES = {1: "1 (x, forward)", 2: "2 (y, up)", 3: "3 (z, right wing)"}
#: Largest spec sheet read [bytes] (a sheet has one row per parameter or group).
MAX_SHEET_BYTES = 5_000_000
#: How a display unit is written in sheets and tables (µg, not ug): :data:`units.UNIT_TEXT`.
UNIT_TEXT = units.UNIT_TEXT


def meaning(p: Parameter | str) -> str:
    """The physical meaning of one parameter with its axes.

    Parameters
    ----------
    p
        A catalogue parameter or its name.

    Returns
    -------
    str
        E.g. ``Theta_12`` → "gyro misalignment: gyro of axis 1 (x, forward) sensitive to
        the rate about axis 2 (y, up)".
    """
    p = CATALOGUE[p] if isinstance(p, str) else p
    i = p.row + 1
    if p.sensor == "initial":
        return p.description
    if p.source == "one":
        what = "gyro drift (bias)" if p.sensor == "gyro" else "accelerometer bias"
        return f"{what}: axis {AXES[i]}"
    j = p.col + 1
    if p.group == "gsens":
        return f"g-sensitive gyro drift: gyro of axis {AXES[i]} per specific force along it"
    inst, drive = (("gyro", "the rate about") if p.sensor == "gyro" else
                   ("accelerometer", "the specific force along"))
    if i == j:
        return f"{inst} scale-factor error: axis {AXES[i]}"
    return (f"{inst} misalignment: {inst} of axis {AXES[i]} sensitive to {drive} "
            f"axis {AXES[j]}")


def group_meaning(group: str, members: list[str]) -> str:
    """Meaning of a group row of a spec sheet (every member listed).

    Parameters
    ----------
    group
        The group name (unused in the text; the members say it).
    members
        The member parameter names, at least one, of one catalogue group.

    Returns
    -------
    str
        The meaning of the first member's kind, "each axis (...)" or "each (ij) of ...".
    """
    first = CATALOGUE[members[0]]
    if len(members) == 1:
        return meaning(first)
    kind = meaning(first).split(":", 1)[0]
    names = ", ".join(members)
    if first.source == "one" or first.row == first.col:
        return f"{kind}: each axis ({names})"
    inst = "gyro" if first.sensor == "gyro" else "accelerometer"
    drive = "the rate about" if first.sensor == "gyro" else "the specific force along"
    return (f"{kind}: {inst} of axis i sensitive to {drive} axis j, each (ij) of {names} "
            f"(axes 1 x forward, 2 y up, 3 z right wing)")


@dataclass(frozen=True)
class SpecSheet:
    """A spec sheet read from a file (:func:`read_spec_sheet`).

    Attributes
    ----------
    path
        The sheet file.
    values
        {parameter or group: "value unit"}, in sheet order.
    rows
        {parameter or group: sheet row}, 1 = the header row.
    """

    path: Path
    values: dict[str, str]
    rows: dict[str, int]

    def where(self, name: str, column: str) -> str:
        """The place of an entry, for error messages.

        Parameters
        ----------
        name
            A parameter or group name of the sheet.
        column
            The column to name (``'parameter'``, ``'value'`` or ``'unit'``).

        Returns
        -------
        str
            ``"<path>: row 3, column 'unit'"``.
        """
        return f"{self.path}: row {self.rows[name]}, column '{column}'"

    @property
    def si(self) -> dict[str, float]:
        """{parameter: SI value} (rad/s, m/s², 1, rad; a group row gives each member of
        the catalogue's group). Raises :class:`~tolsynth.errors.InputError` naming the sheet,
        the row and the column of an unknown name or a bad value/unit."""
        out: dict[str, float] = {}
        for name, text in self.values.items():
            members = (name,) if name in CATALOGUE else GROUPS.get(name)
            if not members:
                raise InputError(f"{self.where(name, 'parameter')}: unknown parameter or "
                                 f"group {name!r}")
            for m in members:
                out[m] = units.parse_quantity(text, CATALOGUE[m].dimension,
                                              where=self.where(name, "unit"))
        return out

    def scaled(self, factor: float) -> SpecSheet:
        """The sheet with every value multiplied by a factor (units and rows kept).

        Parameters
        ----------
        factor
            Dimensionless multiplier of every value.

        Returns
        -------
        SpecSheet
            A new sheet with the same path, names, units and rows.
        """
        return SpecSheet(self.path, {n: str(units.scale_quantity(v, factor,
                                                                 where=self.where(n, "value")))
                                     for n, v in self.values.items()}, dict(self.rows))


def _read_frame(path: Path):
    import pandas as pd

    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            return pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
        if suffix in (".xlsx", ".xlsm"):
            return pd.read_excel(path, sheet_name=0, dtype=object, engine="openpyxl")
    except (OSError, ValueError, UnicodeDecodeError, KeyError) as exc:
        raise InputError(f"{path}: cannot read the spec sheet: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - a broken xlsx raises many kinds (zipfile, xml)
        raise InputError(f"{path}: cannot read the spec sheet ({type(exc).__name__}: "
                         f"{exc})") from None
    raise InputError(f"{path}: a spec sheet must be .csv or .xlsx, got '{path.suffix}'")


def _cell(v) -> str:
    """A cell as text ('' for empty/NaN)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v).strip()


def read_spec_sheet(path: str | Path) -> SpecSheet:
    """Read a spec sheet (``.csv`` or ``.xlsx``, first sheet) with columns ``parameter,
    value, unit`` (case-insensitive; extra columns ignored; empty rows skipped).

    Parameters
    ----------
    path
        The sheet file, ``.csv`` or ``.xlsx``.

    Returns
    -------
    SpecSheet
        {parameter or group: "value unit"}. Names and units are checked by the caller
        (they depend on the model); here: the file, the columns, a number in ``value``, a
        unit where the value is not 0, no name given twice.

    Raises
    ------
    InputError
        One line naming the file, the row (1 = header) and the column.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: spec sheet not found")
    size = path.stat().st_size
    if size > MAX_SHEET_BYTES:
        raise InputError(f"{path}: {size} bytes is too large for a spec sheet (limit "
                         f"{MAX_SHEET_BYTES} bytes; one row per parameter or group)")
    df = _read_frame(path)
    cols = {str(c).strip().lower(): c for c in df.columns}
    missing = [c for c in SPEC_COLUMNS if c not in cols]
    if missing:
        raise InputError(f"{path}: row 1: missing column '{missing[0]}' (a spec sheet has "
                         f"the columns {', '.join(SPEC_COLUMNS)}; found "
                         f"{', '.join(map(str, df.columns)) or 'none'})")
    values: dict[str, str] = {}
    rows: dict[str, int] = {}
    for k, rec in enumerate(df.itertuples(index=False), start=2):
        cell = dict(zip(df.columns, rec, strict=True))
        name, val, unit = (_cell(cell[cols[c]]) for c in SPEC_COLUMNS)
        if not (name or val or unit):
            continue
        if not name:
            raise InputError(f"{path}: row {k}, column 'parameter': empty")
        try:
            x = float(val)
        except ValueError:
            raise InputError(f"{path}: row {k}, column 'value': not a number: {val!r}") from None
        if not math.isfinite(x):
            raise InputError(f"{path}: row {k}, column 'value': not finite: {val!r}")
        if not unit and x != 0.0:
            raise InputError(f"{path}: row {k}, column 'unit': empty (give the unit of "
                             f"{name}, e.g. deg/h, µg, ppm, arcsec)")
        if name in values:
            raise InputError(f"{path}: row {k}, column 'parameter': {name!r} given twice "
                             f"(also in row {rows[name]})")
        values[name] = f"{val} {unit.replace('μ', 'µ')}".strip()    # Greek mu → micro sign
        rows[name] = k
    if not values:
        raise InputError(f"{path}: the spec sheet has no rows")
    return SpecSheet(path=path, values=values, rows=rows)


def round_down(x: float, digits: int = 3) -> float:
    """``x`` to ``digits`` significant digits, rounded towards zero.

    A guaranteed tolerance stays guaranteed when rounded this way.

    Parameters
    ----------
    x
        Any value (0, inf and NaN are returned unchanged).
    digits
        Significant digits kept (≥ 1).

    Returns
    -------
    float
        The rounded value, ``|result| <= |x|``, same sign.
    """
    if x == 0 or not math.isfinite(x):
        return x
    e = math.floor(math.log10(abs(x))) - digits + 1
    q = abs(x) / 10.0**e
    n = math.floor(q * (1 + 1e-12))             # 1.74999999 → 1.74, 1.75 stays 1.75
    return math.copysign(float(f"{n}e{e}"), x)


def spec_rows(model: ErrorModel, si: dict[str, float] | list[float], *, digits: int = 3,
              group: bool = True) -> list[dict]:
    """Rows of a spec-sheet-shaped table of tolerances.

    Read back by :func:`read_spec_sheet` (and a problem's ``spec = "sheet.csv"``) the rows
    give the same half-widths to ``digits`` digits, never larger.

    Parameters
    ----------
    model
        The error model of the values.
    si
        Tolerance half-widths in SI (rad/s, m/s², 1, rad): {parameter: value} with every
        model parameter, or a list of m values in model order.
    digits
        Significant digits of ``value``, rounded towards zero (:func:`round_down`).
    group
        Write one row per group when every member of the catalogue group is in the model
        and their rounded values are equal; False: one row per parameter.

    Returns
    -------
    list of dict
        One dict per row, in model order: ``parameter`` (name or group), ``value`` (in the
        display unit), ``unit`` (µg for ug), ``meaning`` and ``members`` (names).
    """
    vals = dict(zip(model.names, si, strict=True)) if not isinstance(si, dict) else dict(si)
    disp = {p.name: round_down(p.to_display(vals[p.name]), digits) for p in model.params}
    out: list[dict] = []
    done: set[str] = set()
    for p in model.params:
        if p.name in done:
            continue
        members = [n for n in GROUPS.get(p.group, ()) if n in model.names]
        whole = group and len(members) > 1 and set(members) == set(GROUPS[p.group]) and len(
            {disp[n] for n in members}) == 1
        names = members if whole else [p.name]
        done.update(names)
        out.append({"parameter": p.group if whole else p.name, "value": disp[p.name],
                    "unit": units.unit_text(p.display_unit),
                    "meaning": group_meaning(p.group, names) if whole else meaning(p),
                    "members": names})
    return out
