"""Typed exceptions. Every message is one line naming what is wrong (file, row, key, column, unit).

The CLI prints ``str(exc)`` of any :class:`TolsynthError` and exits non-zero without a traceback.
"""

from __future__ import annotations


class TolsynthError(Exception):
    """Base class of all user-facing errors (one-line message).

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.

    Attributes
    ----------
    exit_code : int
        The CLI's exit status for this error: 2 (bad input) here and in the
        :class:`InputError` family, 3 for :class:`SolverError` and its subclasses.
    """

    exit_code = 2

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class InputError(TolsynthError):
    """Bad user input: a file, a column, a key, a unit.

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class TrajectoryError(InputError):
    """A trajectory that cannot be used (validation of CSV/Parquet/ADS-B input).

    The message is prefixed with where the problem is: ``"<source>, row <row>, column
    '<column>': <message>"`` (each part only when given).

    Parameters
    ----------
    message : str
        What is wrong with the trajectory (collapsed to one line).
    source : str or None
        The file (or flight name) the trajectory came from.
    row : int or None
        The offending row of that file.
    column : str or None
        The offending column.

    Attributes
    ----------
    source, row, column
        As given (None when not given).
    """

    def __init__(self, message: str, *, source: str | None = None, row: int | None = None,
                 column: str | None = None) -> None:
        where = []
        if source:
            where.append(str(source))
        if row is not None:
            where.append(f"row {row}")
        if column:
            where.append(f"column '{column}'")
        prefix = (", ".join(where) + ": ") if where else ""
        super().__init__(prefix + message)
        self.source, self.row, self.column = source, row, column


class ProblemError(InputError):
    """A problem file (TOML) that is invalid; the message names file and key.

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class UnitError(InputError):
    """A value with an unknown or mismatched unit.

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class AlignmentError(InputError):
    """Ground alignment asked for a flight that does not start at rest.

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class SolverError(TolsynthError):
    """The convex solver failed.

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """

    exit_code = 3


class InfeasibleError(SolverError):
    """The requirement cannot be met (e.g. fixed values already violate the tolerance).

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class UnboundedError(SolverError):
    """The problem is unbounded (e.g. a parameter that never affects the error and has no cap).

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class InaccurateError(SolverError):
    """The solver stopped without reaching the requested accuracy.

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class OutputError(InputError):
    """An output path that cannot or must not be written (empty, too long, under a file,
    unwritable, an input, or a file tolsynth did not write).

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class SizeError(InputError):
    """A request whose estimated size exceeds the documented limit (refused before any
    allocation; the message gives the estimate and the limit).

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """


class EngineError(InputError):
    """A compute engine that cannot run: an unreachable Dask scheduler (the message gives its
    address and the timeout), a cluster that cannot be started or that lost its workers.

    Parameters
    ----------
    message : str
        What is wrong, naming the file, row, key, column or unit; runs of whitespace
        (newlines included) are collapsed so that the message is one line.
    """
