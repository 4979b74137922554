"""Benchmarks: planning speed on every bundled motion (the paper's Table I), written to BENCHMARKS.md.

Times are wall-clock medians over repeated solves after a warm-up, measured in
this process; the first solve of each motion (which builds the NLP) is reported
apart as the build cost. The IPOPT baseline is timed in the same run. Nothing
here is asserted by the tests: speed is measured, not tested.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from jumpcli.motion import bundled_motions, load_motion
from jumpcli.planner import plan_motion
from jumpcli.reference import build_reference
from jumpcli.robot import mini_cheetah
from jumpcli.trajopt import clear_cache, solve_takeoff

# The paper's Table I (IPOPT on an Intel i7 laptop): motion -> (solve ms, iterations).
PAPER_TABLE_I: dict[str, tuple[float, int]] = {
    "spin180": (57.2, 10),
    "trot_gap": (110.0, 18),
    "trot_hurdle": (110.0, 18),
    "bound_platform": (118.6, 18),
}
PAPER_STATIC_RANGE = "62-78 (11-12 it)"


def machine_description() -> str:
    """CPU model, core count, OS and Python version of this machine."""
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def _time_solver(spec, ref, robot, solver: str, repeats: int) -> dict[str, Any]:
    clear_cache()
    first = solve_takeoff(spec, ref, robot, solver=solver)
    runs = [solve_takeoff(spec, ref, robot, solver=solver) for _ in range(repeats + 1)][1:]  # one more warm-up
    times = np.array([r.solve_time_ms for r in runs])
    return {
        "solver": solver,
        "build_ms": first.build_time_ms,
        "first_solve_ms": first.solve_time_ms,
        "median_ms": float(np.median(times)),
        "max_ms": float(times.max()),
        "iterations": runs[-1].iterations,
        "converged": all(r.success for r in runs) and first.success,
        "used": runs[-1].solver,
    }


def run_planning_bench(repeats: int, output: Path, data_dir: Path, solver: str = "auto") -> list[dict[str, Any]]:
    """Time every bundled motion with ``solver`` and the IPOPT baseline; write the CSV, JSON and markdown."""
    robot = mini_cheetah()
    rows = []
    for name, path in bundled_motions().items():
        spec = load_motion(path)
        ref = build_reference(spec, robot)
        ours = _time_solver(spec, ref, robot, solver, repeats)
        base = _time_solver(spec, ref, robot, "ipopt", repeats)
        plan_ms = []
        for _ in range(3):
            t0 = time.perf_counter()
            plan_motion(spec, robot, solver=solver)
            plan_ms.append((time.perf_counter() - t0) * 1e3)
        paper = PAPER_TABLE_I.get(name)
        rows.append({
            "motion": name, "knots": spec.takeoff.knots, "dt_s": spec.takeoff.dt_s,
            "solver": ours["used"], "median_ms": ours["median_ms"], "max_ms": ours["max_ms"],
            "iterations": ours["iterations"], "build_ms": ours["build_ms"], "converged": ours["converged"],
            "ipopt_median_ms": base["median_ms"], "ipopt_max_ms": base["max_ms"], "ipopt_iterations": base["iterations"],
            "ipopt_converged": base["converged"], "plan_total_median_ms": float(np.median(plan_ms)),
            "paper_ms": paper[0] if paper else None, "paper_iterations": paper[1] if paper else None,
        })
    data_dir.mkdir(parents=True, exist_ok=True)
    meta = {"date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "machine": machine_description(),
            "repeats": repeats, "solver": solver}
    (data_dir / "planning.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    with (data_dir / "planning.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    write_section(output, "planning", _planning_markdown(rows, meta))
    return rows


def _planning_markdown(rows: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    lines = [
        "## Planning speed (the paper's Table I)",
        "",
        f"Measured {meta['date_utc']} on {meta['machine']} by `make bench` "
        f"(`jumpcli bench`): per motion, the takeoff NLP solved {meta['repeats']} times after a warm-up; "
        "median and max wall time of the solver call alone. *build* is the one-off cost of building the NLP "
        "and solver in a fresh process (paid once per motion structure). *plan* is the whole `plan` stage "
        "(reference, NLP, 500 Hz resampling, linearisation, Riccati), median of 3, build excluded. The IPOPT "
        "baseline ran in the same process, same problem. Paper: IPOPT on an Intel i7 laptop.",
        "",
        "| motion | knots | dt (s) | solver | median (ms) | max (ms) | it | IPOPT median (ms) | IPOPT it | build (ms) | plan (ms) | paper (ms, it) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = f"{r['paper_ms']:.1f}, {r['paper_iterations']}" if r["paper_ms"] else PAPER_STATIC_RANGE
        flag = "" if r["converged"] else " (not converged)"
        lines.append(
            f"| {r['motion']} | {r['knots']} | {r['dt_s']:.3f} | {r['solver']}{flag} | {r['median_ms']:.1f} | {r['max_ms']:.1f} | "
            f"{r['iterations']} | {r['ipopt_median_ms']:.1f} | {r['ipopt_iterations']} | {r['build_ms']:.0f} | "
            f"{r['plan_total_median_ms']:.1f} | {paper} |")
    static = [r["median_ms"] for r in rows if r["knots"] == 13]
    running = [r["median_ms"] for r in rows if r["knots"] == 17]
    lines += ["",
              f"Worst median: {max(static):.1f} ms over the 13-knot static motions (target < 10 ms), "
              f"{max(running):.1f} ms over the 17-knot running jumps (target < 15 ms). "
              "Data: `benchmarks/planning.csv`, `benchmarks/planning.json`.", ""]
    return "\n".join(lines)


def write_section(path: Path, key: str, body: str) -> None:
    """Replace (or append) the section between ``<!-- key:start -->`` and ``<!-- key:end -->`` in ``path``."""
    start, end = f"<!-- {key}:start -->", f"<!-- {key}:end -->"
    text = path.read_text() if path.exists() else "# Benchmarks\n\nWritten by the benchmark commands; each section names its machine and date.\n\n"
    block = f"{start}\n{body}\n{end}"
    if start in text and end in text:
        text = text[: text.index(start)] + block + text[text.index(end) + len(end):]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
