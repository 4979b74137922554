"""Compare a batch's results with an earlier results file, case by case (``batch --baseline``, ``compare``).

Rows are matched by case id and controller (the case id hashes the motion text, the track options
and the controller, so a match ran the same thing); rows left over on both sides are then matched
by label and controller when that pair is unique on each side (the same case of the sweep, whose
motion or options changed: the warnings name what). Per matched case:

- **regressed**: it succeeded before and fails now ("success lost"), it landed before and does not
  now, or its landing error grew by more than the threshold (percentage points of the jump
  distance: ``--max-regression PP``; without one, 0.01 pp, below which a change is rounding);
- **improved**: the reverse of each;
- **unchanged** otherwise. Jumps in place (under 5 cm, no error %) change only by success and landing.

Cases only in the new results are "new", only in the baseline "dropped" (named in a warning, not
a regression). ``--max-regression`` makes any regressed case exit 9 (:class:`RegressionError`).

The provenance each row records (:mod:`jumpcli.provenance`) is compared too: a different jumpcli,
dependency, Python, robot model, motion, seed or plugin controller version is a warning naming what
changed, since then a difference may come from it rather than from the code under test.

Also here: the Markdown of a comparison and of a batch's summary (a pull-request comment, a CI job
summary); :mod:`jumpcli.report.summary` draws the comparison as a rich table, :mod:`jumpcli.report.junit` as JUnit.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

from jumpcli.errors import InputError, PlanFileError

__all__ = [
    "NOISE_PP",
    "VERDICTS",
    "CaseChange",
    "Comparison",
    "batch_markdown",
    "change_cells",
    "check_max_regression",
    "compare_rows",
    "comparison_markdown",
    "provenance_warnings",
    "read_results_file",
]

# Without --max-regression, a landing-error change this small (percentage points) is "unchanged".
NOISE_PP: float = 0.01
VERDICTS: tuple[str, ...] = ("regressed", "improved", "unchanged", "new", "dropped")
# Cases named in a warning before "and N more".
_NAMED: int = 3


def check_max_regression(pp: float | None) -> None:
    """Refuse a NaN, infinite or negative ``--max-regression``."""
    if pp is not None and not (math.isfinite(pp) and pp >= 0.0):
        raise InputError(f"--max-regression: expected a finite number of percentage points >= 0, got {pp}")


def read_results_file(path: Path, what: str = "results file") -> list[dict[str, Any]]:
    """The rows of a batch results file (``.jsonl`` or ``.csv``) to compare.

    Raises:
        InputError: no such file, or it holds no rows; PlanFileError: a line that is not a batch row
            (no ``case_id`` and ``controller``).
    """
    from jumpcli.batch import read_results

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such {what}")
    rows = read_results(path)
    for n, row in enumerate(rows, 1):
        if not isinstance(row, dict) or not isinstance(row.get("case_id"), str) \
                or not isinstance(row.get("controller"), str):
            raise PlanFileError(f"{path}: row {n}: not a jumpcli batch row (no case_id and controller)")
    if not rows:
        raise InputError(f"{path}: {what} holds no rows")
    return rows


@dataclass(frozen=True)
class CaseChange:
    """One case of the comparison: what it was (``*_before``, the baseline), what it is, the verdict.

    ``error_pct_*``: landing error, % of the jump distance (None: in place, or it did not land);
    ``error_m_*``: horizontal landing error [m] (None: it did not land). ``matched_by``: "case_id",
    "label" (same label and controller, another case id), or "" for a new or dropped case.
    ``reason``: why the verdict, one line ("success lost: <the failure>", "+2.10 pp > 1 pp").
    """

    case_id: str
    label: str
    controller: str
    verdict: str
    matched_by: str
    success_before: bool | None
    success_after: bool | None
    error_pct_before: float | None
    error_pct_after: float | None
    error_m_before: float | None
    error_m_after: float | None
    reason: str

    @property
    def delta_pp(self) -> float | None:
        """Change of the landing error in percentage points (None unless both have one)."""
        if self.error_pct_before is None or self.error_pct_after is None:
            return None
        return self.error_pct_after - self.error_pct_before


@dataclass(frozen=True)
class Comparison:
    """A results file against a baseline: every case's :class:`CaseChange`, the warnings."""

    baseline: str
    results: str
    max_regression_pp: float | None
    cases: tuple[CaseChange, ...]
    warnings: tuple[str, ...]

    def of(self, verdict: str) -> list[CaseChange]:
        return [c for c in self.cases if c.verdict == verdict]

    @property
    def counts(self) -> dict[str, int]:
        n = Counter(c.verdict for c in self.cases)
        return {v: n.get(v, 0) for v in VERDICTS}

    @property
    def compared(self) -> int:
        return sum(c.matched_by != "" for c in self.cases)

    @property
    def fails(self) -> bool:
        """A threshold was given and some case regressed past it (exit 9)."""
        return self.max_regression_pp is not None and bool(self.of("regressed"))

    def headline(self) -> str:
        """One line: how many were compared and what became of them."""
        n = self.counts
        thr = ("" if self.max_regression_pp is None else f"; --max-regression {self.max_regression_pp:g} pp")
        extra = "".join(f", {n[v]} {v}" for v in ("new", "dropped") if n[v])
        return (f"{_cases(self.compared)} compared with {self.baseline}: {n['regressed']} regressed, "
                f"{n['improved']} improved, {n['unchanged']} unchanged{extra}{thr}")

    def regression_lines(self) -> list[str]:
        """One line per regressed case: label, controller, reason."""
        return [f"{c.label} ({c.controller}): {c.reason}" for c in self.of("regressed")]

    def as_dict(self) -> dict[str, Any]:
        """The ``--json`` form: paths, threshold, counts, every case (with ``delta_pp``), warnings."""
        return {"baseline": self.baseline, "results": self.results, "max_regression_pp": self.max_regression_pp,
                "compared": self.compared, "counts": self.counts, "regressed": self.fails,
                "cases": [{**asdict(c), "delta_pp": c.delta_pp} for c in self.cases],
                "warnings": list(self.warnings)}


def _landed(row: dict[str, Any]) -> bool:
    return row.get("status") == "ok" and row.get("touchdown_com") is not None


def _why_failed(row: dict[str, Any]) -> str:
    failures = row.get("failures") or []
    return str(failures[0] if failures else row.get("error") or row.get("status") or "failed")


def _number(row: dict[str, Any], key: str) -> float | None:
    v = row.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _verdict(before: dict[str, Any], after: dict[str, Any], tol_pp: float, thr: str) -> tuple[str, str]:
    sb, sa = bool(before.get("success")), bool(after.get("success"))
    if sb and not sa:
        return "regressed", f"success lost: {_why_failed(after)}"
    if sa and not sb:
        return "improved", f"success gained (was: {_why_failed(before)})"
    lb, la = _landed(before), _landed(after)
    if lb and not la:
        return "regressed", f"no longer lands: {_why_failed(after)}"
    if la and not lb:
        return "improved", "lands now"
    eb, ea = _number(before, "landing_error_pct"), _number(after, "landing_error_pct")
    if eb is not None and ea is not None:
        d = ea - eb
        if d > tol_pp:
            return "regressed", f"landing error {eb:.2f} % -> {ea:.2f} % ({d:+.2f} pp > {thr})"
        if d < -tol_pp:
            return "improved", f"landing error {eb:.2f} % -> {ea:.2f} % ({d:+.2f} pp)"
        return "unchanged", f"landing error {d:+.2f} pp"
    return "unchanged", "same success" + ("" if la else ", did not land either time")


def _change(before: dict[str, Any] | None, after: dict[str, Any] | None, matched_by: str, tol_pp: float,
            thr: str) -> CaseChange:
    row = after if after is not None else before
    assert row is not None
    if before is not None and after is not None:
        verdict, reason = _verdict(before, after, tol_pp, thr)
    elif after is not None:
        verdict, reason = "new", "not in the baseline"
    else:
        verdict, reason = "dropped", "in the baseline only"

    def get(r: dict[str, Any] | None, key: str) -> Any:
        if r is None:
            return None
        return bool(r.get("success")) if key == "success" else _number(r, key)

    return CaseChange(case_id=str(row["case_id"]), label=str(row.get("label", "")), controller=str(row["controller"]),
                      verdict=verdict, matched_by=matched_by,
                      success_before=get(before, "success"), success_after=get(after, "success"),
                      error_pct_before=get(before, "landing_error_pct"), error_pct_after=get(after, "landing_error_pct"),
                      error_m_before=get(before, "landing_error_horizontal_m"),
                      error_m_after=get(after, "landing_error_horizontal_m"), reason=reason)


def _match(baseline: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]]
           ) -> tuple[list[tuple[dict | None, dict | None, str]], list[tuple[dict, dict]]]:
    """Pairs (before, after, matched_by) in the order of ``rows`` then the dropped ones; and the pairs
    matched by label (whose provenance differs by construction)."""
    by_id = {(r["case_id"], r["controller"]): r for r in baseline}
    used: set[tuple[str, str]] = set()
    pairs: list[tuple[dict | None, dict | None, str]] = []
    pending: list[int] = []
    for r in rows:
        key = (r["case_id"], r["controller"])
        if key in by_id:
            pairs.append((by_id[key], r, "case_id"))
            used.add(key)
        else:
            pending.append(len(pairs))
            pairs.append((None, r, ""))
    left = [r for r in baseline if (r["case_id"], r["controller"]) not in used]
    label_counts = Counter((r.get("label"), r["controller"]) for r in left)
    new_counts = Counter((pairs[i][1].get("label"), pairs[i][1]["controller"]) for i in pending)
    left_by_label = {(r.get("label"), r["controller"]): r for r in left}
    by_label: list[tuple[dict, dict]] = []
    for i in pending:
        r = pairs[i][1]
        key = (r.get("label"), r["controller"])
        if label_counts.get(key) == 1 and new_counts.get(key) == 1:
            b = left_by_label[key]
            pairs[i] = (b, r, "label")
            by_label.append((b, r))
            used.add((b["case_id"], b["controller"]))
    pairs += [(r, None, "") for r in baseline if (r["case_id"], r["controller"]) not in used]
    return pairs, by_label


def compare_rows(baseline: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]], *,
                 baseline_name: str = "baseline", results_name: str = "results",
                 max_regression_pp: float | None = None) -> Comparison:
    """Compare ``rows`` (the new results) with ``baseline`` case by case (see the module docstring)."""
    check_max_regression(max_regression_pp)
    tol = NOISE_PP if max_regression_pp is None else max_regression_pp
    thr = f"{NOISE_PP:g} pp" if max_regression_pp is None else f"--max-regression {max_regression_pp:g} pp"
    pairs, by_label = _match(baseline, rows)
    # In the order of label and controller: the same for a file's rows (as cases finished) and a batch's.
    cases = tuple(sorted((_change(b, a, how, tol, thr) for b, a, how in pairs),
                         key=lambda c: (c.label, c.controller, c.case_id)))
    warnings = provenance_warnings(baseline, rows, [(b, a) for b, a, how in pairs if how], baseline_name)
    dropped = [c for c in cases if c.verdict == "dropped"]
    if dropped:
        warnings.append(f"{_cases(len(dropped))} of the baseline not in {results_name}: "
                        f"{_some(f'{c.label} ({c.controller})' for c in dropped)}")
    if by_label:
        warnings.append(f"{_cases(len(by_label))} matched by label and controller only (another case id: the "
                        f"motion or track options changed)")
    return Comparison(baseline=baseline_name, results=results_name, max_regression_pp=max_regression_pp,
                      cases=cases, warnings=tuple(warnings))


def _cases(n: int) -> str:
    return f"{n} case" + ("" if n == 1 else "s")


def _some(items: Iterable[str]) -> str:
    items = list(items)
    more = f" and {len(items) - _NAMED} more" if len(items) > _NAMED else ""
    return "; ".join(items[:_NAMED]) + more


def _values(rows: Iterable[dict[str, Any]], get: Any) -> list[str]:
    """The distinct values ``get(provenance)`` takes over the rows that have a provenance, in order."""
    seen: dict[str, None] = {}
    for r in rows:
        p = r.get("provenance")
        if isinstance(p, dict):
            v = get(p)
            if v is not None:
                seen[str(v)] = None
    return list(seen)


def _short(value: str) -> str:
    """A SHA-256 as its first 12 hex digits; anything else as it is."""
    return value[:12] if len(value) == 64 and all(ch in "0123456789abcdef" for ch in value) else value


def provenance_warnings(baseline: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]],
                        matched: Sequence[tuple[dict[str, Any], dict[str, Any]]],
                        baseline_name: str = "baseline") -> list[str]:
    """What differs between the conditions the baseline and the new rows were made under, one line each.

    Compared: jumpcli's version, Python's, each dependency's, the robot model's MJCF hash, over all
    rows; per matched case (``matched``: (before, after) pairs) its motion hash, seed and controller
    (origin and version). Rows without a provenance (written by an older jumpcli) are named once.
    """
    out: list[str] = []
    for name, rs in ((baseline_name, baseline), ("this run", rows)):
        missing = sum(not isinstance(r.get("provenance"), dict) for r in rs)
        if missing:
            out.append(f"{name}: {missing} of {len(rs)} rows record no provenance (an older jumpcli): their "
                       f"versions, robot and motion are not compared")
    deps = sorted({k for r in [*baseline, *rows] if isinstance(r.get("provenance"), dict)
                   for k in (r["provenance"].get("dependencies") or {})})
    checks: list[tuple[str, Any]] = [("jumpcli", lambda p: p.get("jumpcli_version")),
                                     ("Python", lambda p: p.get("python"))]
    checks += [(d, (lambda d: lambda p: (p.get("dependencies") or {}).get(d))(d)) for d in deps]
    checks.append(("robot MJCF sha256", lambda p: (p.get("robot") or {}).get("mjcf_sha256")))
    changed = []
    for what, get in checks:
        before, after = _values(baseline, get), _values(rows, get)
        if before and after and before != after:
            changed.append(f"{what} {'/'.join(map(_short, before))} -> {'/'.join(map(_short, after))}")
    if changed:
        out.append(f"{baseline_name} was made under other conditions: {'; '.join(changed)}")
    per_case: dict[str, list[str]] = {}
    for b, a in matched:
        pb, pa = b.get("provenance"), a.get("provenance")
        if not (isinstance(pb, dict) and isinstance(pa, dict)):
            continue
        name = f"{a.get('label', a['case_id'])} ({a['controller']})"
        for what, get in (("motion sha256", lambda p: p.get("motion_sha256")), ("seed", lambda p: p.get("seed")),
                          ("controller", lambda p: _origin(p.get("controller")))):
            vb, va = get(pb), get(pa)
            if vb != va:
                per_case.setdefault(what, []).append(f"{name}: {_short(str(vb))} -> {_short(str(va))}")
    for what, items in per_case.items():
        out.append(f"{what} differs in {_cases(len(items))}: {_some(items)}")
    return out


def _origin(c: Any) -> str | None:
    if not isinstance(c, dict):
        return None
    if c.get("kind") == "built-in":
        return "built-in"
    return f"{c.get('target')} ({c.get('distribution') or 'not installed'} {c.get('version') or ''})".replace(" )", ")")


# --------------------------------------------------------------------------- Markdown


def _md(text: Any) -> str:
    """A Markdown table cell: pipes escaped, one line."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _yes(v: bool | None) -> str:
    return "-" if v is None else ("yes" if v else "no")


def _err(pct: float | None, m: float | None, unit: bool = True) -> str:
    if pct is not None:
        return f"{pct:.2f}" + (" %" if unit else "")
    return "-" if m is None else f"{m * 100:.1f}" + (" cm" if unit else "")


def change_cells(c: CaseChange) -> tuple[str, str, str]:
    """(success, landing error, change) of a case as text: "yes -> no", "2.93 -> 3.10 %", "+0.17 pp"
    ("1.2 -> 1.5 cm" for a jump in place; "-" where a side has none)."""
    success = f"{_yes(c.success_before)} -> {_yes(c.success_after)}"
    before, after = _err(c.error_pct_before, c.error_m_before), _err(c.error_pct_after, c.error_m_after)
    if before != "-" and after != "-" and before[-2:] == after[-2:]:       # one unit for both
        before = _err(c.error_pct_before, c.error_m_before, unit=False)
    error = f"{before} -> {after}"
    if c.delta_pp is not None:
        delta = f"{c.delta_pp:+.2f} pp"
    elif c.error_m_before is not None and c.error_m_after is not None:
        delta = f"{(c.error_m_after - c.error_m_before) * 100:+.1f} cm"
    else:
        delta = "-"
    return success, error, delta


def comparison_markdown(cmp: Comparison, heading: str = "###") -> str:
    """The comparison for a pull-request comment: headline, one row per case (regressions first), warnings."""
    order = {v: i for i, v in enumerate(VERDICTS)}
    lines = [f"{heading} Against the baseline", "", _md(cmp.headline()), "",
             "| case | controller | success | landing error | change | verdict |", "|---|---|---|---|---:|---|"]
    for c in sorted(cmp.cases, key=lambda c: order[c.verdict]):
        success, error, delta = change_cells(c)
        verdict = f"**{c.verdict}**" if c.verdict == "regressed" else c.verdict
        lines.append(f"| {_md(c.label)} | {_md(c.controller)} | {success} | {error} | {delta} | {verdict} |")
    if cmp.of("regressed"):
        lines += ["", "Regressions:", ""] + [f"- {_md(line)}" for line in cmp.regression_lines()]
    if cmp.warnings:
        lines += [""] + [f"> warning: {_md(w)}" for w in cmp.warnings]
    return "\n".join(lines) + "\n"


def batch_markdown(title: str, summary: Sequence[Any], *, comparison: Comparison | None = None,
                   shortfalls: Sequence[str] = (), lost: Sequence[str] = ()) -> str:
    """A batch's summary in Markdown (``batch --summary-md``): per controller (the terminal table's
    columns, :class:`jumpcli.batch.ControllerSummary`), what fell short, lost cases, the comparison."""

    def f(v: float | None, spec: str) -> str:
        return "-" if v is None else format(v, spec)

    lines = [f"## {_md(title)}", "", "| controller | cases | success | mean % | median % | max % | not landed |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for s in summary:
        lines.append(f"| {_md(s.controller)} | {s.count} | {s.succeeded}/{s.count} | {f(s.mean_error_pct, '.2f')} | "
                     f"{f(s.median_error_pct, '.2f')} | {f(s.max_error_pct, '.2f')} | {s.not_landed} |")
    lines += ["", "Landing error in % of the jump distance."]
    if shortfalls:
        lines += ["", "Short of the thresholds:", ""] + [f"- {_md(s)}" for s in shortfalls]
    if lost:
        lines += ["", "Lost (no row; `--resume` runs them again):", ""] + [f"- {_md(s)}" for s in lost]
    text = "\n".join(lines) + "\n"
    if comparison is not None:
        text += "\n" + comparison_markdown(comparison)
    return text
