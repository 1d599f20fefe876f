"""The repository's text speaks for itself: no references to tickets or to design notes
kept outside it (a ticket number or a section of a notes file says nothing to a reader of
the code), and no absolute paths to data outside the repository (the tests and problems
read only files in it)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: what is scanned: the package, tests, benchmarks, problems, docs and the top-level files
SCANNED = ("tolsynth", "tests", "benchmarks", "problems", "docs", "examples", ".ci", "README.md",
           "mkdocs.yml", "pyproject.toml")
TEXT_SUFFIXES = {".py", ".md", ".toml", ".csv", ".yml", ".yaml", ".txt", ".cfg", ".json", ""}
#: the patterns are assembled so that this file does not match itself
#: the word for a ticket followed by its number (any case, singular or plural, with or
#: without "#"), and the design-notes file's name in capitals ("notes" in lower case is an
#: ordinary word: an import report's notes)
TICKET = re.compile(r"(?i:\bissues?\s+#?\d+)|\b" + "NO" + r"TES\b")
OUTSIDE = re.compile("/" + r"work/|/home/[a-z]|/Users/[A-Za-z]")


def _text_files() -> list[Path]:
    files: list[Path] = []
    for name in SCANNED:
        p = ROOT / name
        if p.is_file():
            files.append(p)
        elif p.is_dir():
            files += [f for f in sorted(p.rglob("*")) if f.is_file()
                      and f.suffix in TEXT_SUFFIXES and "__pycache__" not in f.parts]
    return files


def _hits(pattern: re.Pattern[str], files: list[Path]) -> list[str]:
    out = []
    for f in files:
        if f.suffix == ".csv" and f.stat().st_size > 100_000:     # data, not prose
            continue
        for k, line in enumerate(f.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if pattern.search(line):
                out.append(f"{f.relative_to(ROOT)}:{k}: {line.strip()[:120]}")
    return out


def test_scan_covers_the_repository() -> None:
    files = _text_files()
    names = {f.relative_to(ROOT).as_posix() for f in files}
    assert "README.md" in names and "tolsynth/__init__.py" in names
    assert len(files) > 100


def test_no_ticket_or_design_note_references() -> None:
    hits = _hits(TICKET, _text_files())
    assert not hits, "references to tickets or design notes:\n" + "\n".join(hits)


def test_no_absolute_paths_outside_the_repository() -> None:
    hits = _hits(OUTSIDE, _text_files())
    assert not hits, "absolute paths outside the repository:\n" + "\n".join(hits)


def test_patterns_catch_what_they_must() -> None:
    """The checks themselves: the forms that were removed are caught, ordinary words not."""
    ticket, notes = "iss" + "ue", "NO" + "TES"
    caught = [f"Random errors ({ticket} 12)", f"{ticket}s 9 (part) and 10",
              f"{ticket.title()} 10, items 1–5", f"see {notes} §3", f"({notes} E3, E4)",
              f"{ticket} #7"]
    passed = ["rep.notes.append(x)", "the notes give the gaps", "an issue with the data",
              f"t{ticket} 3", "Notes: none"]
    assert all(TICKET.search(s) for s in caught)
    assert not any(TICKET.search(s) for s in passed)
    assert OUTSIDE.search("/" + "work/shared/data/adsb") and not OUTSIDE.search("problems/data")
