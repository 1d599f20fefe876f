"""The documented API has numpydoc docstrings that say what a caller must pass and gets back.

What is checked: every public object the API reference renders — the flat namespace
``tolsynth.<Name>`` and the members (``__all__``, else the functions and classes defined
there) of every module named by a ``:::`` directive in docs/reference/api.md, with the
public methods and properties of their classes — is validated by ``numpydoc.validate``.

Enforced numpydoc codes, each because a reader of the rendered page or of ``help()`` needs it:

- GL08 (no docstring), SS01 (no summary line);
- PR01 (a parameter not documented), PR02 (a documented parameter that does not exist),
  PR07 (a parameter without a description), PR10 (``name:type`` without the space, which
  numpydoc and mkdocstrings then read as a parameter named ``name:type``);
- RT01 (a function returning a value has no Returns section), RT03 (a return value without
  description), YD01 (a generator without Yields).

For a class, PR01/PR02 are replaced by the same check against Parameters *or* Attributes:
the fields of a dataclass are its constructor's parameters, and the result classes document
them as attributes (a reader gets them back, rarely passes them).

Beyond numpydoc: every parameter and return value annotated as a NumPy array names its shape
in its description (``(n,)``, ``(E, 2, m)`` …). Units are named in words in the same
descriptions (``[s]``-style brackets break the Markdown rendering, see
:func:`test_no_bracketed_text_read_as_markdown_links`); no pattern can tell a unit from a
shape letter, so units are reviewed, not matched.

Not enforced: the style codes (GL01–GL03 quote and blank-line placement, SS02–SS06 summary
capitalisation, punctuation, mood and single-line length, PR08/PR09 and RT04/RT05 description
capitalisation and full stop), PR04/PR05/PR06 and RT02 (parameter types: the type
annotations carry them, and mkdocstrings renders those), ES01 (extended summary), SA01 (See
Also) and EX01 (Examples: the tutorials and examples/ are executed examples) — none of them
changes what a reader learns.

Objects documented before this check that still fail it are listed in
tests/data/docstring_debt.txt, which may only shrink: a listed object that passes fails the
test until it is removed from the list, and a new object must pass. In the flat namespace
the list holds only class entries (dataclass fields not yet under Attributes) and methods of
the modules already at their line allowance (trajectory, maps, results: they must be split
before their docstrings can grow).
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

numpydoc_validate = pytest.importorskip("numpydoc.validate")
from numpydoc.docscrape import NumpyDocString  # noqa: E402

import tolsynth  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
API_PAGE = ROOT / "docs" / "reference" / "api.md"
ENFORCED = {"GL08", "SS01", "PR01", "PR02", "PR07", "PR10", "RT01", "RT03", "YD01"}
#: what ``filters`` of a ``:::`` directive hide besides private names (none at present)
HIDDEN: set[str] = set()
SHAPE = re.compile(r"\((?:[^()]*,[^()]*|[\w*]+,?)\)")
DEBT_FILE = Path(__file__).with_name("data") / "docstring_debt.txt"


def _debt() -> set[str]:
    lines = DEBT_FILE.read_text(encoding="utf-8").splitlines() if DEBT_FILE.exists() else []
    return {s.strip() for s in lines if s.strip() and not s.startswith("#")}


def _documented_modules() -> list[str]:
    return re.findall(r"^::: (tolsynth[\w.]*)\s*$", API_PAGE.read_text(encoding="utf-8"), re.M)


def _module_members(modname: str) -> Iterator[tuple[str, object]]:
    mod = importlib.import_module(modname)
    names = getattr(mod, "__all__", None)
    if names is None:
        names = [n for n, o in vars(mod).items()
                 if getattr(o, "__module__", None) == modname
                 and (inspect.isclass(o) or inspect.isfunction(o))]
    for name in names:
        obj = getattr(mod, name)
        if name.startswith("_") or not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        yield f"{modname}.{name}", obj
        if inspect.isclass(obj):
            yield from _class_members(f"{modname}.{name}", obj)


def _class_members(path: str, cls: type) -> Iterator[tuple[str, object]]:
    for name, attr in vars(cls).items():
        if name.startswith("_") or name in HIDDEN:
            continue
        if inspect.isfunction(attr) or isinstance(attr, property | classmethod | staticmethod):
            yield f"{path}.{name}", getattr(cls, name)


def documented_objects() -> dict[str, object]:
    """Import path → object of everything the API reference renders (flat namespace first)."""
    out: dict[str, object] = {}
    for name in sorted(tolsynth._LAZY):
        obj = getattr(tolsynth, name)
        path = f"{tolsynth._LAZY[name]}.{name}"
        out[path] = obj
        if inspect.isclass(obj):
            out.update(_class_members(path, obj))
    for modname in _documented_modules():
        for path, obj in _module_members(modname):
            out.setdefault(path, obj)
    return out


def _flat_namespace() -> set[str]:
    paths = {f"{mod}.{name}" for name, mod in tolsynth._LAZY.items()}
    return {p for p in documented_objects() if p in paths or p.rsplit(".", 1)[0] in paths}


def _names(section: list) -> set[str]:
    return {n.strip().lstrip("*") for item in section for n in item.name.split(",")}


def _array_problems(obj: object, doc: NumpyDocString) -> list[str]:
    """Array parameters and returns whose description names no shape."""
    func = obj.fget if isinstance(obj, property) else obj
    if inspect.isclass(func) or not callable(func):
        return []
    sig = inspect.signature(func)
    described = {n.strip(): p.type + " " + " ".join(p.desc) for p in doc["Parameters"]
                 for n in p.name.split(",")}    # "ndarray, shape (n,)" in the type line
    out = [f"parameter {n!r} is an array; name its shape" for n, p in sig.parameters.items()
           if "ndarray" in str(p.annotation) and n in described
           and not SHAPE.search(described[n])]
    if "ndarray" in str(sig.return_annotation) and not isinstance(obj, property):
        returns = " ".join(" ".join(r.desc) + " " + r.type for r in doc["Returns"])
        if doc["Returns"] and not SHAPE.search(returns):
            out.append("returns an array; name its shape in Returns")
    return out


def problems(path: str, obj: object) -> list[str]:
    """The enforced numpydoc errors of one object, and its array descriptions without shape."""
    result = numpydoc_validate.validate(path)
    is_class = inspect.isclass(obj)
    out = [f"{c} {m}" for c, m in result["errors"]
           if c in ENFORCED and not (is_class and c in ("PR01", "PR02"))]
    doc = NumpyDocString(inspect.getdoc(obj) or "")
    if is_class:
        params = [n for n, p in inspect.signature(obj).parameters.items()
                  if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        known = _names(doc["Parameters"]) | _names(doc["Attributes"])
        out += [f"PR01 parameter {n!r} in neither Parameters nor Attributes"
                for n in params if n not in known]
        out += [f"PR02 unknown parameter {n!r}" for n in _names(doc["Parameters"])
                if n not in params]
    else:
        out += _array_problems(obj, doc)
    return out


@pytest.fixture(scope="module")
def all_problems() -> dict[str, list[str]]:
    return {p: probs for p, o in documented_objects().items() if (probs := problems(p, o))}


def test_the_check_covers_the_rendered_api() -> None:
    objs = documented_objects()
    assert len(_documented_modules()) >= 20
    assert len(objs) > 300
    for path in ("tolsynth.app.solution.solve", "tolsynth.core.trajectory.Trajectory.duration",
                 "tolsynth.synth.solve.box", "tolsynth.app.problem.Problem.with_spec"):
        assert path in objs, path


def test_the_check_catches_what_it_must() -> None:
    """The check itself: an undocumented parameter, a missing Returns and an array without a
    shape are caught; a complete docstring passes."""
    import numpy as np

    def bad(x: np.ndarray, y: float) -> np.ndarray:
        """Sum.

        Parameters
        ----------
        x
            Positions, m.
        """
        return x + y

    def good(x: np.ndarray) -> np.ndarray:
        """Double.

        Parameters
        ----------
        x
            Positions (n, 3), m.

        Returns
        -------
        np.ndarray
            2 x, shape (n, 3), m.
        """
        return 2 * x

    import sys
    mod = sys.modules[__name__]
    mod._bad, mod._good = bad, good
    bad.__module__ = good.__module__ = __name__
    bad_problems = problems(f"{__name__}._bad", bad)
    assert {p.split()[0] for p in bad_problems} >= {"PR01", "RT01"}
    assert any("shape" in p for p in bad_problems)
    assert problems(f"{__name__}._good", good) == []


def test_flat_namespace_debt_is_bounded(all_problems: dict[str, list[str]]) -> None:
    """The flat namespace ``tolsynth.<Name>``: every function and method passes but for the
    ones of modules at their size allowance (tests/test_architecture.py), and the class
    entries (dataclass fields not yet listed under Attributes)."""
    flat = _flat_namespace() & _debt()
    at_limit = ("tolsynth.core.trajectory.", "tolsynth.core.maps.", "tolsynth.synth.results.")
    objs = documented_objects()
    bad = sorted(p for p in flat if not inspect.isclass(objs[p]) and not p.startswith(at_limit))
    assert not bad, "flat-namespace debt outside the modules at their size limit: " + str(bad)


def test_documented_modules_pass_or_are_listed(all_problems: dict[str, list[str]]) -> None:
    debt = _debt()
    new = {p: v for p, v in all_problems.items() if p not in debt}
    assert not new, "\n".join(f"{p}: {'; '.join(v)}" for p, v in sorted(new.items()))


def test_debt_only_shrinks(all_problems: dict[str, list[str]]) -> None:
    fixed = sorted(_debt() - set(all_problems))
    assert not fixed, ("these now pass: remove them from tests/data/docstring_debt.txt:\n"
                       + "\n".join(fixed))


#: ``]`` then ``[`` (at most one space between): Python-Markdown reads ``time[0] [s]`` as a
#: reference link ``[0][s]`` and mkdocs-autorefs then looks for an object named ``s``: the
#: text disappears from the page (or the strict build fails)
REFERENCE_LINK = re.compile(r"\] ?\[")
CODE = re.compile(r"``.*?``|`[^`]*`", re.S)


def _markdown_text(doc: str) -> str:
    """A docstring without its inline code and its indented ``::`` literal blocks."""
    doc = CODE.sub("", doc)
    return re.sub(r"::\n\n(?:(?: {4,}.*)?\n)+", "::\n", doc + "\n")


def test_no_bracketed_text_read_as_markdown_links() -> None:
    """No rendered docstring has ``][`` outside inline code (write ``time[-1]`` in backticks
    and units as "in s", not "[s]")."""
    objs = dict(documented_objects())
    for modname in _documented_modules():
        objs[modname] = importlib.import_module(modname)
    bad = []
    for path, obj in objs.items():
        target = obj.fget if isinstance(obj, property) else obj
        text = _markdown_text(inspect.getdoc(target) or "")
        bad += [f"{path}: ...{text[max(m.start() - 30, 0):m.end() + 10]!r}"
                for m in REFERENCE_LINK.finditer(text)]
    assert not bad, "\n".join(bad)
    assert REFERENCE_LINK.search(_markdown_text("time[-1] − time[0] [s].")) is not None
    assert REFERENCE_LINK.search(_markdown_text("``time[-1] − time[0]``, in s.")) is None


def test_api_page_hides_no_public_member() -> None:
    """The ``:::`` directives filter out private names only (a filter that hides a public
    member to get a docstring past the Markdown renderer hides it from the reader)."""
    text = API_PAGE.read_text(encoding="utf-8")
    assert re.findall(r"filters:\s*(\[.*\])", text) == []
