"""What an identification writes (issue 18, "Outputs"), from an :class:`~.identifiability.Identification`:

* :func:`identified_toml`: ``identified.toml``'s text, a ``[plant_params]`` table of every fitted value (a frozen
  one at its nominal value, with the reason as a comment) and the same values as a commented ``[params]``
  table for the controller's model;
* :func:`summary`: identify.json's parameter and solver part (the command adds ``fit`` and ``validation``, the
  per-signal errors it gets from the replay, and ``engine_s``);
* :func:`parameter_table`: report.md's parameter table, and :func:`correlation_table` its correlation matrix.

The ``identify`` command (:mod:`.command`) writes them, with the errors of :mod:`.run`.
"""
from __future__ import annotations

import math

from ..files import toml_value
from ..params import Params
from .identifiability import Identification


def identified_values(idf: Identification, base: Params = Params()) -> dict[str, object]:
    """``{field: value}`` of every fitted field (a vector field whole, its other entries from ``base``)."""
    p = idf.spec.to_params(idf.result.values, base)
    return {name: getattr(p, name) for name in dict.fromkeys(q.name for q in idf.spec.params)}


def identified_toml(idf: Identification, base: Params = Params(), *, header: str = "") -> str:
    """identified.toml: a scenario (or ``--params FILE``) reads its ``[plant_params]`` table."""
    frozen = {idf.spec.params[i].name for i in idf.frozen}
    reasons = {idf.spec.params[i].label: r for i, r in idf.frozen.items()}
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines += [f"# identified by mecanum-twin identify (fit file: {idf.spec.source}; status: {idf.status})",
              "# parameters the data did not determine are at their nominal value, said below and in identify.json",
              "[plant_params]"]
    values = identified_values(idf, base)
    for name, v in values.items():
        note = "; ".join(f"{k}: {reasons[k]}" for k in reasons if k == name or k.startswith(name + "["))
        comment = f"   # not identifiable, {note}" if name in frozen or note else ""
        lines.append(f"{name} = {toml_value(v)}{comment}")
    lines += ["", "# The same values for the controller's model (uncomment to give the controller the identified",
              "# robot too; the paper's controller is designed on its nominal Table 1):", "# [params]"]
    lines += [f"# {name} = {toml_value(v)}" for name, v in values.items()]
    return "\n".join(lines) + "\n"


def summary(idf: Identification) -> dict:
    """identify.json's ``parameters``, ``correlation``, the frozen parameters per round and the solver's counts."""
    return {
        "parameters": idf.parameters(),
        "correlation": idf.correlation(),
        "frozen": [idf.spec.params[i].key for i in idf.frozen],
        "iterations": sum(r.njev for r in idf.rounds),
        "evaluations": sum(r.nfev for r in idf.rounds),
        "batches": idf.batches,
        "runs": sum(r.runs for r in idf.rounds),
        "rounds": len(idf.rounds),
        "wall_s": sum(r.wall_s for r in idf.rounds),
        "status": idf.status,
        "message": idf.result.message,
    }


def _g(x) -> str:
    return "-" if x is None else ("inf" if isinstance(x, float) and math.isinf(x) else f"{x:.5g}")


def parameter_table(idf: Identification) -> str:
    """report.md's parameter table (Markdown)."""
    rows = ["| parameter | unit | nominal | identified | 95 % interval | identifiable | reason |",
            "|---|---|---|---|---|---|---|"]
    for key, e in idf.parameters().items():
        ci = "-" if e["ci95"] is None else f"[{_g(e['ci95'][0])}, {_g(e['ci95'][1])}]"
        ok = {True: "yes", False: "**no**", None: "?"}[e["identifiable"]]
        rows.append(f"| `{key.removeprefix('plant_params.')}` | {e['unit'] or '-'} | {_g(e['nominal'])} | "
                    f"{_g(e['value'])} | {ci} | {ok} | {e['reason'] or ''} |")
    return "\n".join(rows) + "\n"


def correlation_table(idf: Identification) -> str:
    """report.md's correlation matrix of the free parameters (Markdown)."""
    c = idf.correlation()
    if not c["labels"]:
        return "(no correlation: the fit was interrupted or nothing was free)\n"
    rows = ["| | " + " | ".join(f"`{n}`" for n in c["labels"]) + " |", "|---" * (len(c["labels"]) + 1) + "|"]
    for n, row in zip(c["labels"], c["matrix"]):
        rows.append(f"| `{n}` | " + " | ".join("-" if x is None else f"{x:+.2f}" for x in row) + " |")
    return "\n".join(rows) + "\n"
