"""The one report of a measurement: its lines as printed, its figures beside their targets, its tables, as JSON.

A measurement module's ``run(rep, **options)`` calls :meth:`Report.line`, :meth:`Report.figure` and
:meth:`Report.table`; ``python -m benchmarks docs`` renders the figures and tables into docs/performance.md.
"""
from __future__ import annotations

import json
import math
import operator
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]      # the checkout the harness runs in
OUT = ROOT / "out" / "bench"                    # default place of the JSON records (gitignored /out/)
_OPS = {"<=": operator.le, "<": operator.lt, ">=": operator.ge, ">": operator.gt}


@dataclass
class Figure:
    label: str
    value: float
    unit: str = ""
    target: tuple[str, float] | None = None     # ("<=", 5.0): the value must be <= 5
    digits: str = ".3g"
    note: str = ""

    @property
    def met(self) -> bool | None:
        if self.target is None or not math.isfinite(self.value):
            return None if self.target is None else False
        return _OPS[self.target[0]](self.value, self.target[1])

    def text(self) -> str:
        return f"{self.value:{self.digits}}{' ' + self.unit if self.unit else ''}"

    def target_text(self) -> str:
        if self.target is None:
            return ""
        op, v = self.target
        return f"{op} {v:g}{' ' + self.unit if self.unit else ''}: " + ("met" if self.met else "NOT met")


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    title: str = ""

    def markdown(self) -> list[str]:
        out = [f"| {' | '.join(self.header)} |", "|" + "---|" * len(self.header)]
        return out + [f"| {' | '.join(str(c) for c in r)} |" for r in self.rows]


@dataclass
class Report:
    command: str                                    # the command line that made it: python -m benchmarks ...
    settings: str = ""                              # what it ran (sizes, durations) in one line
    lines: list[str] = field(default_factory=list)
    figures: dict[str, Figure] = field(default_factory=dict)
    tables: dict[str, Table] = field(default_factory=dict)
    data: dict = field(default_factory=dict)        # anything else worth keeping (JSON-able)
    quiet: bool = False

    def line(self, text: str = "") -> None:
        self.lines.append(text)
        if not self.quiet:
            print(text, flush=True)

    def setting(self, text: str) -> None:
        """The one line saying what was run (sizes, durations, repeats): printed and shown in the docs."""
        self.settings = text
        self.line(text)

    def figure(self, key: str, label: str, value: float, unit: str = "", target=None, digits: str = ".3g",
               note: str = "") -> Figure:
        f = self.figures[key] = Figure(label, float(value), unit, target, digits, note)
        t = f.target_text()
        self.line(f"  {label}: {f.text()}" + (f" ({note})" if note else "") + (f"   target {t}" if t else ""))
        return f

    def table(self, key: str, header: list[str], rows: list[list], title: str = "") -> Table:
        t = self.tables[key] = Table(list(header), [[str(c) for c in r] for r in rows], title)
        if title:
            self.line(title)
        for ln in t.markdown():
            self.line(ln)
        return t

    def to_json(self, machine: dict) -> dict:
        d = asdict(self)
        d.pop("quiet")
        for k, f in self.figures.items():
            d["figures"][k]["met"] = f.met
        return {"machine": machine, **d}


def write_json(path: Path, reports: list[Report], machine: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    body = [r.to_json(machine) for r in reports]
    path.write_text(json.dumps(body[0] if len(body) == 1 else body, indent=1, default=_plain) + "\n")
    return path


def _plain(x):
    """numpy scalars and arrays, tuples of them, paths: as JSON values."""
    if hasattr(x, "tolist"):
        return x.tolist()
    return str(x)


def replace_marked(text: str, start: str, end: str, body: list[str]) -> str | None:
    """``text`` with the lines between the markers ``start`` and ``end`` replaced by ``body``; None without them."""
    if start not in text or end not in text:
        return None
    return re.sub(re.escape(start) + ".*?" + re.escape(end), lambda _: "\n".join([start, *body, end]), text,
                  count=1, flags=re.S)


def write_marked(path: Path, name: str, body: list[str]) -> bool:
    """``path``'s block between ``<!-- name -->`` and ``<!-- /name -->`` replaced by ``body``; False where the
    markers are absent (the file left alone)."""
    new = replace_marked(path.read_text() if path.exists() else "", f"<!-- {name} -->", f"<!-- /{name} -->", body)
    if new is not None:
        path.write_text(new)
    return new is not None
