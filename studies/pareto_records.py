"""Reference levels too long to rerun on every ``make pareto``, as they were measured.

A bending family's refine 3 takes hours on 2 ranks (free bending 6.17 h, the block 2.92 h).
``make pareto`` runs refine 1 and 2 itself and runs refine 3 only when asked (``--levels 1 2 3``).
Without this record a clean clone would extrapolate two levels at a borrowed order, a wider and,
for the block force, a wrong error bar.  ``pareto_records.toml`` keeps each such run's row: the
family's quantities, DOFs, Newton iterations, wall time and the commits it ran on.

A recorded level stands in for a level that has no finished run here on one condition: every
level this invocation has a run of must agree with the record's own run of that level, in the
key quantity, to ``AGREE`` (a tenth) of the recorded reference's error estimate.  Mixing a
recorded level with fresh ones then moves the reference by less than a tenth of its error bar.
A level that moved further makes the record stale: it is not used, and the reason names the
level and its change.  Where no level of the family ran (``--skip-reference``), the record is
used unchecked, and says so.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from .richardson import richardson, unextrapolated

RECORDS = Path(__file__).with_name("pareto_records.toml")
AGREE = 0.1  # of the recorded reference's relative error estimate


def load_records(path: Path = RECORDS) -> dict[str, dict[int, dict[str, Any]]]:
    """{family: {level: row}} from the TOML's ``[<family>.r<level>]`` tables."""
    data = tomllib.loads(path.read_text())
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for family, levels in data.items():
        for name, row in levels.items():
            if not (name.startswith("r") and name[1:].isdigit()):
                raise ValueError(f"{path.name}: [{family}.{name}]: a level is named r<refine>, e.g. r3")
            out.setdefault(family, {})[int(name[1:])] = row
    return out


def recorded_estimate(levels: dict[int, dict[str, Any]], key: str) -> float | None:
    """The relative error estimate of the reference the record's own levels give for ``key``
    (three levels: Richardson's GCI, or the last change where no order shows; two: the change)."""
    vals = [levels[lv].get(key) for lv in sorted(levels)]
    if len(vals) < 2 or not all(isinstance(v, float) for v in vals):
        return None
    if len(vals) >= 3:
        return float(richardson((vals[-3], vals[-2], vals[-1]), tuple(sorted(levels))[-3:])["error_estimate_rel"])
    return float(unextrapolated(vals[0], vals[1], "")["error_estimate_rel"])


def recorded_rows(family: str, key: str, rows: list[dict[str, Any]],
                  records: dict[str, dict[int, dict[str, Any]]] | None = None
                  ) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """The recorded reference rows (``reference_r<level>``) for the family's recorded levels that
    ``rows`` lacks (no run reached ``key``), and what was checked: ``([], None)`` where nothing is
    recorded or nothing is missing, ``([], note)`` where the record is stale."""
    levels = (load_records() if records is None else records).get(family, {})
    have = {int(r["label"].removeprefix("reference_r")): r[key] for r in rows
            if r["label"].startswith("reference_r") and isinstance(r.get(key), float)}
    missing = sorted(lv for lv in levels if lv not in have)
    if not missing:
        return [], None
    estimate = recorded_estimate(levels, key)
    tol = AGREE * estimate if estimate else 0.0
    # this invocation's levels against the record's own run of them
    checked = {lv: v / levels[lv][key] - 1.0 for lv, v in sorted(have.items())
               if isinstance(levels.get(lv, {}).get(key), float)}
    made_on = {lv: levels[lv].get("made_on", "?") for lv in missing}
    note: dict[str, Any] = {"levels": missing, "key": key, "tolerance_rel": tol, "checked": checked, "made_on": made_on}
    moved = {lv: d for lv, d in checked.items() if abs(d) > tol}
    if moved:
        lv, d = max(moved.items(), key=lambda kv: abs(kv[1]))
        why = f"stale: refine {lv} of this invocation is {100 * d:+.4f} % from the record's, beyond {100 * tol:.4f} %"
        return [], {**note, "used": False, "why": why}
    why = "; ".join(f"refine {lv} recorded, run on {made_on[lv]}" for lv in missing) + "; "
    why += (f"refine {', '.join(map(str, checked))} of this invocation agree with the record's to "
            f"{100 * max(map(abs, checked.values())):.4f} % (at most {100 * tol:.4f} %)" if checked
            else "not checked: no level of the family ran in this invocation")
    recorded = [{"label": f"reference_r{lv}", "status": "recorded", **levels[lv]} for lv in missing]
    return recorded, {**note, "used": True, "why": why}
