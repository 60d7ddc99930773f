"""`muc-ros bench`: run every area's benchmark and write bench/RESULTS.md.

Each area module in AREAS exposes `run(quick: bool) -> list[BenchRow]` and measures its baseline in
the same run, so the ratios hold even on a noisy machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import platform
import shlex
import sys
import time
import traceback
from datetime import datetime, timezone
from typing import TYPE_CHECKING, List, Sequence

from muc_ros.bench.machine import cpu_model, cpu_tag, kernel_env, load_note, torch_capability, vector_extensions

if TYPE_CHECKING:  # numpy stays out of `muc-ros --help`
    from muc_ros.eval.timing import BenchRow

# area name -> module; the order is the order of the report
AREAS = {
    "body": "muc_ros.bench.body",
    "fusion": "muc_ros.bench.fusion",
    "sync": "muc_ros.bench.sync",
    "markers": "muc_ros.ros.bench_markers",  # plain rclpy messages are its baseline
    "latency": "muc_ros.bench.latency",
    "replay": "muc_ros.bench.replay",
    "landmarks": "muc_ros.bench.landmarks",
    "subject": "muc_ros.bench.subject",
    # last: its 2-thread SMPLer-X passes leave the process slower for the 1-thread areas after it
    "encoders": "muc_ros.bench.encoders",
}


def machine_info() -> List[str]:
    import torch

    from muc_ros.fusion.precision import native_bf16

    gpu = "CUDA " + torch.cuda.get_device_name(0) if torch.cuda.is_available() else "none"
    return [
        f"- CPU: {cpu_model()}, {os.cpu_count()} cores; GPU: {gpu}",
        f"- vector extensions: {' '.join(vector_extensions()) or 'unknown'}; torch kernels: {torch_capability()}; "
        f"native bf16: {'yes' if native_bf16() else 'no'}",
        f"- kernel overrides: {' '.join(kernel_env()) or 'none'}",
        f"- Python {platform.python_version()}, torch {torch.__version__}, {platform.system()} {platform.release()}",
    ]


def format_rows(rows: Sequence[BenchRow]) -> List[str]:
    lines = [
        "| group | case | value | baseline | ratio | target | note | cpu | load |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        base = f"{r.baseline:.3g} {r.unit} ({r.baseline_name})" if r.baseline is not None else ""
        ratio = f"{r.ratio:.2f}x" if r.ratio is not None else ""
        lines.append(f"| {r.group} | {r.case} | {r.value:.3g} {r.unit} | {base} | {ratio} | {r.target} | {r.note} "
                     f"| {r.cpu} | {r.load} |")
    return lines


def run_bench(args: argparse.Namespace) -> int:
    selected = args.only or list(AREAS)
    unknown = [a for a in selected if a not in AREAS]
    if unknown:
        print(f"bench: unknown area(s) {', '.join(unknown)} (allowed: {', '.join(AREAS)})", file=sys.stderr)
        return 2
    command = "muc-ros " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else "muc-ros bench"
    rows: List[BenchRow] = []
    failures: List[str] = []
    t_start = time.perf_counter()
    for area in selected:
        print(f"[bench] {area} ...", flush=True)
        t0 = time.perf_counter()
        load_before = load_note()
        try:
            area_rows = importlib.import_module(AREAS[area]).run(quick=args.quick)
        except Exception as exc:  # one area failing must not lose the others' numbers
            failures.append(f"- {area}: {type(exc).__name__}: {exc}")
            traceback.print_exc()
            continue
        load = f"{load_before} -> {load_note().split(' / ')[0].removeprefix('load ')}" if load_before else ""
        area_rows = [dataclasses.replace(r, cpu=cpu_tag(), load=load) for r in area_rows]
        rows.extend(area_rows)
        print("\n".join(format_rows(area_rows)[2:]))
        print(f"[bench] {area} done in {time.perf_counter() - t0:.1f} s", flush=True)
    report = [
        "# Benchmark results",
        "",
        f"Command: `{command}`  ",
        f"Date: {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}, total {time.perf_counter() - t_start:.0f} s"
        f"{' (quick mode)' if args.quick else ''}",
        "",
        "Machine:",
        *machine_info(),
        "",
        "Ratios are baseline / value, both measured in this same run (higher is better). Each row names the CPU "
        "it ran on (model; vector extensions; torch's kernel level; kernel overrides) and the 1-minute load "
        "average before -> after its area.",
        "",
        *format_rows(rows),
    ]
    if failures:
        report += ["", "Areas that failed:", *failures]
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        f.write("\n".join(report) + "\n")
    print(f"[bench] wrote {args.out}")
    return 1 if failures else 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="run every benchmark and write bench/RESULTS.md",
        description="Run the benchmarks of every area (body layer vs smplx, fusion vs number of views, "
        "marker fast path vs plain, synchroniser, end-to-end latency, replay speed, encoders) with "
        "their baselines in the same run, and write a Markdown report.",
    )
    p.add_argument("--quick", action="store_true", help="fewer repeats and sizes (about 2 minutes in all)")
    p.add_argument("--only", nargs="+", metavar="AREA", help=f"run only these areas ({', '.join(AREAS)})")
    p.add_argument("--out", default="bench/RESULTS.md", help="report path (default: %(default)s)")
    p.set_defaults(func=run_bench)
