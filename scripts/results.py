#!/usr/bin/env python3
"""docs/results.md, every measurement of polylight, generated from docs/results.json.

    scripts/results.py            write docs/results.md (atomically: a temporary file in docs/, then a rename)
    scripts/results.py --check    exit 1 if docs/results.md is not what docs/results.json generates
    scripts/results.py --json FILE --output FILE [--check]    the same with other files

docs/results.json is a list of entries, one per measurement. Every entry is an
object with these fields:

    id        unique name, [a-z0-9-]; the section's anchor (docs/results.md#id)
    title     the section's heading
    date      ISO date (YYYY-MM-DD) of the measurement
    machine   where it ran, e.g. "2-core x86-64 VM, 24 GiB, shared; quiet"
    command   the command that produced the numbers (a string, or a list of strings)
    table     optional: {"columns": [str, ...], "rows": [[str, ...], ...]}
    values    optional: {label: value}, both strings
    notes     optional: [sentence, ...], Markdown

and at least one of table, values and notes. Numbers are strings, kept exactly
as measured (no float formatting). A note may link another entry as
[text](#id). Edit the JSON, then run this script; scripts/test.sh runs
`--check`. Python 3 standard library only.
"""

from __future__ import annotations

import argparse
import datetime
import difflib
import json
import os
import re
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_JSON = REPO / "docs" / "results.json"
DEFAULT_OUTPUT = REPO / "docs" / "results.md"

REQUIRED = ("id", "title", "date", "machine", "command")
OPTIONAL = ("table", "values", "notes")
ID_PATTERN = re.compile(r"[a-z0-9]+(?:-[a-z0-9]+)*")
LINK_PATTERN = re.compile(r"\]\(#([^)]*)\)")


class ResultsError(Exception):
    """docs/results.json is malformed; the message lists every problem, each
    naming the entry (by id, or by position when it has none) and the field."""


def _name(index: int, entry: object) -> str:
    if isinstance(entry, dict) and isinstance(entry.get("id"), str) and entry["id"]:
        return f"entry {entry['id']!r}"
    return f"entry #{index + 1} (no id)"


def _is_text(value: object) -> bool:
    return isinstance(value, str) and value.strip() != ""


def validate(entries: object) -> list[str]:
    """The problems of a parsed results.json, as messages; empty when it is valid."""
    if not isinstance(entries, list):
        return ["the top level must be a list of entries"]
    errors: list[str] = []
    seen: dict[str, int] = {}
    for i, entry in enumerate(entries):
        where = _name(i, entry)
        if not isinstance(entry, dict):
            errors.append(f"{where}: must be an object")
            continue
        for key in entry:
            if key not in REQUIRED + OPTIONAL:
                errors.append(f"{where}: unknown field {key!r}")
        for key in REQUIRED:
            if key not in entry:
                errors.append(f"{where}: missing field {key!r}")
            elif key == "command":
                cmd = entry[key]
                cmds = cmd if isinstance(cmd, list) else [cmd]
                if not cmds or not all(_is_text(c) for c in cmds):
                    errors.append(f"{where}: field 'command' must be a non-empty string or list of strings")
                elif any("`" in c or "\n" in c for c in cmds):
                    errors.append(f"{where}: field 'command' must not contain backticks or newlines")
            elif not _is_text(entry[key]):
                errors.append(f"{where}: field {key!r} must be a non-empty string")
        ident = entry.get("id")
        if _is_text(ident):
            if not ID_PATTERN.fullmatch(ident):
                errors.append(f"{where}: field 'id' must be lower-case letters, digits and single hyphens")
            if ident in seen:
                errors.append(f"{where}: field 'id' repeats entry #{seen[ident] + 1}'s")
            else:
                seen[ident] = i
        date = entry.get("date")
        if _is_text(date):
            try:
                if datetime.date.fromisoformat(date).isoformat() != date:
                    raise ValueError
            except ValueError:
                errors.append(f"{where}: field 'date' must be an ISO date YYYY-MM-DD, not {date!r}")
        if not any(key in entry for key in OPTIONAL):
            errors.append(f"{where}: needs at least one of 'table', 'values', 'notes'")
        if "table" in entry:
            errors += _validate_table(where, entry["table"])
        if "values" in entry:
            values = entry["values"]
            if not isinstance(values, dict) or not values:
                errors.append(f"{where}: field 'values' must be a non-empty object")
            else:
                for label, value in values.items():
                    if not _is_text(label) or not _is_text(value):
                        errors.append(f"{where}: field 'values' entry {label!r} must map a string to a string")
        if "notes" in entry:
            notes = entry["notes"]
            if not isinstance(notes, list) or not notes:
                errors.append(f"{where}: field 'notes' must be a non-empty list of strings")
            else:
                for k, note in enumerate(notes):
                    if not _is_text(note) or "\n" in note:
                        errors.append(f"{where}: field 'notes' item {k + 1} must be a one-line string")
    # Links between entries, once every id is known.
    for i, entry in enumerate(entries):
        if isinstance(entry, dict) and isinstance(entry.get("notes"), list):
            for note in entry["notes"]:
                if isinstance(note, str):
                    for target in LINK_PATTERN.findall(note):
                        if target not in seen:
                            errors.append(f"{_name(i, entry)}: field 'notes' links #{target}, which is no entry's id")
    return errors


def _validate_table(where: str, table: object) -> list[str]:
    if not isinstance(table, dict) or set(table) != {"columns", "rows"}:
        return [f"{where}: field 'table' must be an object with exactly 'columns' and 'rows'"]
    columns, rows = table["columns"], table["rows"]
    if not isinstance(columns, list) or not columns or not all(_is_text(c) for c in columns):
        return [f"{where}: field 'table.columns' must be a non-empty list of strings"]
    if not isinstance(rows, list) or not rows:
        return [f"{where}: field 'table.rows' must be a non-empty list of rows"]
    errors = []
    for r, row in enumerate(rows):
        if not isinstance(row, list) or not all(isinstance(c, str) and "\n" not in c for c in row):
            errors.append(f"{where}: field 'table.rows' row {r + 1} must be a list of one-line strings")
        elif len(row) != len(columns):
            errors.append(
                f"{where}: field 'table.rows' row {r + 1} has {len(row)} cells, but there are {len(columns)} columns"
            )
    return errors


def load(json_path: Path) -> list[dict]:
    """The entries of `json_path`, validated; raises ResultsError."""
    try:
        entries = json.loads(Path(json_path).read_text(encoding="utf-8"))
    except OSError as e:
        raise ResultsError(f"{json_path}: cannot read: {e.strerror or e}") from None
    except json.JSONDecodeError as e:
        raise ResultsError(f"{json_path}: not JSON: {e}") from None
    errors = validate(entries)
    if errors:
        raise ResultsError(f"{json_path}: {len(errors)} problem(s):\n" + "\n".join(f"  {e}" for e in errors))
    return entries


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render(entries: list[dict]) -> str:
    """The Markdown of docs/results.md for validated `entries`."""
    out = [
        "*Generated by `scripts/results.py` from `docs/results.json`: do not edit by hand; "
        "edit the JSON and run `scripts/results.py`.*",
        "",
        "# polylight: measured results",
        "",
        "Every measurement of polylight: what was measured, when, on which machine and with which "
        "command. The machine is shared and its speed drifts between hours, so absolute times are "
        "indicative; ratios measured within one run (interleaved frames, alternating runs) carry "
        "the weight. Why the code is as it is, measured: [perf.md](perf.md); the comparison with "
        "Mitsuba 3 in full: [vs_mitsuba.md](vs_mitsuba.md).",
        "",
    ]
    out += [f"* [{e['title']}](#{e['id']})" for e in entries]
    for e in entries:
        cmd = e["command"]
        cmds = " and ".join(f"`{c}`" for c in (cmd if isinstance(cmd, list) else [cmd]))
        out += ["", f'<a id="{e["id"]}"></a>', "", f"## {e['title']}", ""]
        out.append(f"Measured {e['date']} on {e['machine']} with {cmds}.")
        if "table" in e:
            columns, rows = e["table"]["columns"], e["table"]["rows"]
            out += ["", "| " + " | ".join(map(_cell, columns)) + " |", "|" + "---|" * len(columns)]
            out += ["| " + " | ".join(map(_cell, row)) + " |" for row in rows]
        if "values" in e or "notes" in e:
            out.append("")
            out += [f"* {label}: {value}" for label, value in e.get("values", {}).items()]
            out += [f"* {note}" for note in e.get("notes", [])]
    return "\n".join(out) + "\n"


def generate(json_path: Path) -> str:
    """docs/results.md's text as `json_path` generates it; raises ResultsError."""
    return render(load(json_path))


def write(json_path: Path, output: Path) -> None:
    """Writes the generated text to `output` atomically (a temporary file in
    its folder, then os.replace); raises ResultsError before touching it if
    the JSON is invalid."""
    text = generate(json_path)
    output = Path(output)
    fd, tmp = tempfile.mkstemp(dir=output.parent, prefix=f".{output.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, output)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def check(json_path: Path, output: Path) -> tuple[bool, str]:
    """Whether `output` is exactly what `json_path` generates, and a message
    saying so (with the first lines of the difference when it is not);
    raises ResultsError if the JSON is invalid."""
    want = generate(json_path)
    try:
        have = Path(output).read_text(encoding="utf-8")
    except FileNotFoundError:
        return False, f"{output} is missing: run scripts/results.py to generate it from {json_path}"
    if have == want:
        return True, f"{output} is up to date with {json_path}"
    diff = list(
        difflib.unified_diff(
            have.splitlines(), want.splitlines(), f"{output} (as it is)", f"{output} (from {json_path})", lineterm=""
        )
    )
    shown = "\n".join(diff[:40]) + ("\n…" if len(diff) > 40 else "")
    return False, (
        f"{output} is not what {json_path} generates (edited by hand, or the JSON changed without "
        f"regenerating): run scripts/results.py\n{shown}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="do not write; exit 1 if the output is not up to date")
    ap.add_argument("--json", type=Path, default=DEFAULT_JSON, help="the results (default: docs/results.json)")
    ap.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="the Markdown (default: docs/results.md)")
    args = ap.parse_args(argv)
    try:
        if args.check:
            ok, message = check(args.json, args.output)
            print(message, file=sys.stdout if ok else sys.stderr)
            return 0 if ok else 1
        write(args.json, args.output)
    except ResultsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
