#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
r"""Fails when the README or a document quotes a measured figure that differs from its source.

A figure copied from a generated table is written between two HTML comments, which GitHub does
not render:

    <!-- figure: docs/BENCHMARKS.md | default (`Params::icp()`) | -->0.99×<!-- /figure -->

The first field is the file that holds the figure: docs/BENCHMARKS.md (written by
bench/speed/run_speed.py), docs/icp_basin_tables.md (bench/icp_basin/report.py),
docs/accuracy/tables.md (bench/accuracy), or the CI-time record in docs/RELIABILITY.md. The rest,
after the first " | ", is an anchor: text that occurs in that file. "A >> B" means the first line
containing B after the first line containing A; a part that starts with "#" must be a whole
heading line. The anchor's line is the figure's source: a table row alone, any other line together
with the lines after it up to the next blank line. Every number in the quoted figure must be a
number of its source (167,198 = 167198; 2.50 = 2.5).

Inside a Markdown table row (a line starting with "|") GitHub splits cells at every "|", comments
included, so there the marker escapes each of its own "|" as "\|", the separator and the anchor's:

    | kde | <!-- figure: docs/icp_basin_tables.md \| \| kde \| 26 / -->26 / 72 / 4<!-- /figure --> |

The checker reads "\|" as "|" in both places; outside tables the plain form is the usual one.

Besides, README.md may write a ratio (0.99×) or a duration (20 min) only inside such a marker,
and no document but docs/RELIABILITY.md may write a CI time ("40 min 2 s") outside one, so that a
new figure cannot skip its source.

Run by scripts/test.sh. When a study or benchmark is rerun, rerun this: each failure names the
quoting file and line, the source line and the numbers to copy from it.
  /usr/bin/python3 scripts/check_figures.py          check (exit 1 on any disagreement)
  /usr/bin/python3 scripts/check_figures.py --list   print every quoted figure with its source
"""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
# Where figures are quoted. CHANGELOG.md is history: it keeps the figures of its time.
QUOTING = ["README.md", "docs/*.md", "docs/**/*.md"]
# The separator and an anchor's own "|" may be written "\|" (needed inside a Markdown table row).
MARKER = re.compile(r"<!--\s*figure:\s*(?P<source>[^\s|\\]+)\s*\\?\|\s*(?P<anchor>.*?)\s*-->"
                    r"(?P<figure>.*?)<!--\s*/figure\s*-->", re.S)
NUMBER = re.compile(r"\d[\d,]*(?:\.\d+)?(?:[eE][+-]?\d+)?")
# Figures that must come with a source: (files, pattern, what).
UNMARKED = [
    # 0.99×, not the 4×4 of a matrix or the 3×N of a shape
    (["README.md"], re.compile(r"\d(?:\.\d+)?\s?×(?!\s?[0-9A-Za-z])"), "a ratio"),
    (["README.md"], re.compile(r"\d+(?:\.\d+)?\s?min\b"), "a duration"),
    (None, re.compile(r"\d+ min \d+ s\b"), "a CI time"),
]
UNMARKED_EXEMPT = {"docs/RELIABILITY.md"}  # holds the CI-time record itself


def numbers(text):
    """The numbers written in text, as floats (thousands separators dropped)."""
    out = []
    for token in NUMBER.findall(text):
        token = token.rstrip(",")
        if re.fullmatch(r"\d{1,3}(?:,\d{3})+(?:\.\d+)?", token):
            token = token.replace(",", "")
        out.extend(float(t) for t in token.split(",") if t)
    return out


def source_text(lines, anchor):
    """(line number, text) of the anchor's source, or (None, why)."""
    start = 0
    parts = [p.strip() for p in anchor.split(">>")]
    for k, part in enumerate(parts):
        for i in range(start, len(lines)):
            line = lines[i].strip()
            if (line == part) if part.startswith("#") else (part in lines[i]):
                start = i
                break
        else:
            return None, f"anchor part {part!r} not found" + (" after the previous part" if k else "")
    first = lines[start]
    if first.lstrip().startswith("|"):
        return start + 1, first
    block = [first]
    for line in lines[start + 1:]:
        if not line.strip():
            break
        block.append(line)
    return start + 1, " ".join(block)


def quoting_files():
    seen = set()
    for pattern in QUOTING:
        for path in sorted(ROOT.glob(pattern)):
            if path.is_file() and path not in seen:
                seen.add(path)
                yield path


def main(argv):
    listing = "--list" in argv
    errors = []
    checked = 0
    cache = {}
    for path in quoting_files():
        rel = path.relative_to(ROOT).as_posix()
        text = path.read_text(encoding="utf-8")
        for m in MARKER.finditer(text):
            line_no = text.count("\n", 0, m.start()) + 1
            where = f"{rel}:{line_no}"
            src = m["source"]
            src_path = ROOT / src
            if not src_path.is_file():
                errors.append(f"{where}: source {src} does not exist")
                continue
            lines = cache.setdefault(src, src_path.read_text(encoding="utf-8").splitlines())
            anchor = m["anchor"].replace("\\|", "|")
            src_line, src_text = source_text(lines, anchor)
            if src_line is None:
                errors.append(f"{where}: {src}: {src_text} (anchor {anchor!r})")
                continue
            quoted = numbers(m["figure"])
            if not quoted:
                errors.append(f"{where}: the figure {m['figure']!r} has no number")
                continue
            have = numbers(src_text)
            missing = [q for q in quoted if q not in have]
            checked += 1
            if listing:
                print(f"{where}: {m['figure'].strip()!r}  <-  {src}:{src_line}")
            if missing:
                errors.append(
                    f"{where}: quotes {m['figure'].strip()!r}, but {src}:{src_line} has no "
                    f"{', '.join(f'{q:g}' for q in missing)}; copy the figure from it:\n"
                    f"    {src_text.strip()[:300]}")
        # Figures written without a marker.
        bare = MARKER.sub(lambda m: " " * len(m[0]), text)
        for files, pattern, what in UNMARKED:
            if (files is not None and rel not in files) or (files is None and rel in UNMARKED_EXEMPT):
                continue
            for hit in pattern.finditer(bare):
                line_no = bare.count("\n", 0, hit.start()) + 1
                errors.append(f"{rel}:{line_no}: {what} ({hit[0]!r}) without a figure marker naming "
                              "its source (see scripts/check_figures.py)")
    for e in errors:
        print(f"check_figures: {e}", file=sys.stderr)
    if errors:
        print(f"check_figures: {len(errors)} problem(s); {checked} quoted figure(s) checked",
              file=sys.stderr)
        return 1
    print(f"check_figures: {checked} quoted figures agree with their sources", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
