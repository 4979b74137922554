"""JUnit XML of a batch (``batch --junit``, ``compare --junit``): the report CI servers display natively.

One ``<testsuite>`` per controller, one ``<testcase>`` per jump under it (``classname``
``jumpcli.<sweep>.<controller>``, ``name`` the case's label, ``time`` its wall time). A case
whose jump failed is a ``<failure>`` (message: what went wrong first); one that could not be
planned or simulated, or whose controller failed, an ``<error>`` (its status and error); one that
regressed against the baseline (:mod:`jumpcli.baseline`) a ``<failure type="regression">``; a case
the batch lost (its worker died) an ``<error type="lost">``. Every test case's numbers (target,
touchdown, landing error, liftoff velocity error, orientation error, saturation, the baseline's)
are its ``<system-out>``, and a failure's too; each suite's ``<properties>`` are the provenance
its rows record (jumpcli, dependencies, robot).

Note that a failed jump is a failure in the report even when the batch's thresholds pass (exit 0):
the exit code is the verdict, the report shows every case.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Sequence

from jumpcli.atomic import write_text_atomic

__all__ = ["junit_xml", "write_junit"]

# Characters XML 1.0 cannot hold (a MuJoCo message could carry one).
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def _text(value: Any) -> str:
    return _NOT_XML.sub("?", str(value))


def _vec(v: Any, spec: str = "+.3f") -> str:
    return "-" if not v else ", ".join(format(float(x), spec) for x in v)


def case_numbers(row: dict[str, Any], change: Any = None) -> str:
    """The numbers of one case, one per line (a test case's ``<system-out>``)."""
    lines = [f"motion: {row.get('motion', '-')}, controller: {row['controller']}, status: {row.get('status', '-')}"]
    if row.get("target_landing") is not None:
        lines.append(f"target COM (x, y): {_vec(row['target_landing'][:2])} m")
    lines.append(f"touchdown COM (x, y): {_vec((row.get('touchdown_com') or [])[:2])} m")
    err_m, pct = row.get("landing_error_horizontal_m"), row.get("landing_error_pct")
    if err_m is not None:
        dist = row.get("jump_distance_m")
        lines.append(f"landing error: {err_m:.4f} m" + ("" if pct is None else f", {pct:.2f} % of {dist:.3f} m"))
    if row.get("liftoff_velocity_error"):
        lines.append(f"liftoff velocity error: {_vec(row['liftoff_velocity_error'])} m/s")
    if row.get("max_orientation_error_deg") is not None:
        lines.append(f"max orientation error: {row['max_orientation_error_deg']:.2f} deg")
    if row.get("torque_saturation_ticks") is not None:
        lines.append(f"torque saturation: {row['torque_saturation_ticks']} ticks, QP failures: "
                     f"{row.get('qp_failures', 0)}")
    if row.get("tick_time_us_median") is not None:
        lines.append(f"controller tick: median {row['tick_time_us_median']:.0f} us")
    for f in row.get("failures") or []:
        lines.append(f"failure: {f}")
    if row.get("error"):
        lines.append(f"error: {row['error']}")
    if change is not None and change.matched_by:
        before = "-" if change.error_pct_before is None else f"{change.error_pct_before:.2f} %"
        lines.append(f"baseline: success {'yes' if change.success_before else 'no'}, landing error {before}; "
                     f"{change.verdict}: {change.reason}")
    return "\n".join(lines)


def _properties(parent: ET.Element, rows: Sequence[dict[str, Any]]) -> None:
    prov = next((r["provenance"] for r in rows if isinstance(r.get("provenance"), dict)), None)
    if prov is None:
        return
    props = ET.SubElement(parent, "properties")
    items = [("jumpcli_version", prov.get("jumpcli_version")), ("python", prov.get("python"))]
    items += [(f"dependency.{k}", v) for k, v in sorted((prov.get("dependencies") or {}).items())]
    robot = prov.get("robot") or {}
    items += [("robot", robot.get("name")), ("robot.mjcf_sha256", robot.get("mjcf_sha256"))]
    for name, value in items:
        if value is not None:
            ET.SubElement(props, "property", name=name, value=_text(value))


def junit_xml(rows: Sequence[dict[str, Any]], *, name: str, comparison: Any = None,
              lost: Sequence[tuple[Any, str]] = ()) -> str:
    """The JUnit XML document of ``rows`` (batch result rows) as text.

    ``name``: the sweep's (suites ``<name> <controller>``); ``comparison``: a
    :class:`jumpcli.baseline.Comparison` of these rows (its regressions are failures); ``lost``:
    (case, reason) pairs of cases the batch lost (:class:`jumpcli.errors.LostCasesError`).
    """
    changes = {} if comparison is None else {(c.case_id, c.controller): c for c in comparison.cases}
    by_controller: dict[str, list[tuple[str, dict[str, Any] | None, str]]] = {}
    for r in rows:
        by_controller.setdefault(r["controller"], []).append(("row", r, ""))
    for case, reason in lost:
        by_controller.setdefault(case.controller, []).append((case.label, None, reason))
    root = ET.Element("testsuites", name=_text(f"jumpcli {name}"))
    totals = {"tests": 0, "failures": 0, "errors": 0, "time": 0.0}
    for controller, items in by_controller.items():
        suite = ET.SubElement(root, "testsuite", name=_text(f"{name} {controller}"))
        _properties(suite, [r for _, r, _ in items if r is not None])
        n = {"tests": 0, "failures": 0, "errors": 0, "time": 0.0}
        for label, row, lost_reason in items:
            n["tests"] += 1
            classname = _text(f"jumpcli.{name}.{controller}")
            if row is None:
                tc = ET.SubElement(suite, "testcase", classname=classname, name=_text(label), time="0")
                err = ET.SubElement(tc, "error", type="lost", message=_text(f"lost: {lost_reason}; --resume runs it "
                                                                             f"again"))
                err.text = _text(lost_reason)
                n["errors"] += 1
                continue
            wall = float(row.get("wall_time_s") or 0.0)
            n["time"] += wall
            tc = ET.SubElement(suite, "testcase", classname=classname, name=_text(row.get("label", row["case_id"])),
                               time=f"{wall:.3f}")
            change = changes.get((row["case_id"], row["controller"]))
            numbers = case_numbers(row, change)
            regressed = change is not None and change.verdict == "regressed"
            status = row.get("status")
            if status not in (None, "ok"):
                msg = f"{status}: {row.get('error') or (row.get('failures') or ['-'])[0]}"
                if regressed:
                    msg += f"; regressed: {change.reason}"
                el = ET.SubElement(tc, "error", type=_text(status), message=_text(msg))
                n["errors"] += 1
            elif not row.get("success") or regressed:
                parts = []
                if regressed:
                    parts.append(f"regressed: {change.reason}")
                if not row.get("success"):
                    parts.append(f"the jump failed: {(row.get('failures') or ['-'])[0]}")
                el = ET.SubElement(tc, "failure", type="regression" if regressed else "jump failed",
                                   message=_text("; ".join(parts)))
                n["failures"] += 1
            else:
                el = None
            if el is not None:
                el.text = _text(numbers)
            ET.SubElement(tc, "system-out").text = _text(numbers)
        for k, v in n.items():
            totals[k] += v
        suite.set("tests", str(n["tests"]))
        suite.set("failures", str(n["failures"]))
        suite.set("errors", str(n["errors"]))
        suite.set("skipped", "0")
        suite.set("time", f"{n['time']:.3f}")
    root.set("tests", str(totals["tests"]))
    root.set("failures", str(totals["failures"]))
    root.set("errors", str(totals["errors"]))
    root.set("time", f"{totals['time']:.3f}")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit(path: Path, rows: Sequence[dict[str, Any]], *, name: str, comparison: Any = None,
                lost: Sequence[tuple[Any, str]] = ()) -> Path:
    """Write :func:`junit_xml` to ``path`` atomically (:mod:`jumpcli.atomic`); returns ``path``."""
    return write_text_atomic(path, junit_xml(rows, name=name, comparison=comparison, lost=lost))
