"""`make bench`: run every registered benchmark, print its figures, write ``build/bench.json``.

A benchmark module exposes ``run() -> list[dict]`` returning entries ``{name, value, unit}`` and
``FIGURES``, the names it may write (``<...>`` stands for a measured part, such as a function
name); list it in ``BENCH_MODULES``. A figure whose name its module does not declare fails the
run (after writing the file), so a rename also changes ``FIGURES`` and ``bench/figure_names.txt``
(compared by tests/test_bench_figures.py). Figures are measured (simulator cycle counts, process timers),
never assumed. ``python -m bench --list`` prints the declared names without running anything.
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import sys
from pathlib import Path

BENCH_MODULES: list[str] = ["bench.preisach", "bench.models", "bench.sim", "bench.tcs", "bench.firmware", "bench.heater", "bench.current", "bench.link",
                            "bench.link_profile", "bench.imu", "bench.bend_loop", "bench.adaptive"]
FIGURE_NAMES_FILE = Path(__file__).resolve().parent / "figure_names.txt"


def declared_figures(module: str) -> tuple[str, ...]:
    return tuple(importlib.import_module(module).FIGURES)


def figure_names() -> list[str]:
    """Every benchmark module's declared figure names, sorted (the content of figure_names.txt)."""
    return sorted({name for module in BENCH_MODULES for name in declared_figures(module)})


def _pattern(declared: str) -> re.Pattern[str]:
    return re.compile("".join(".+" if part.startswith("<") else re.escape(part)
                              for part in re.split(r"(<[^<>]+>)", declared)) + r"\Z")


def undeclared(names: list[str], declared: tuple[str, ...]) -> list[str]:
    patterns = [_pattern(d) for d in declared]
    return [n for n in names if not any(p.match(n) for p in patterns)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench")
    parser.add_argument("--out", type=Path, default=Path("build/bench.json"))
    parser.add_argument("--only", action="append", default=[], help="run only modules whose name contains this")
    parser.add_argument("--list", action="store_true", help="print the declared figure names and exit")
    args = parser.parse_args(argv)
    if args.list:
        print("\n".join(figure_names()))
        return 0
    results: list[dict] = []
    problems: list[str] = []
    for name in BENCH_MODULES:
        if args.only and not any(s in name for s in args.only):
            continue
        print(f"== {name}", flush=True)
        entries = importlib.import_module(name).run()
        for entry in entries:
            if not {"name", "value", "unit"} <= entry.keys():
                raise ValueError(f"{name}: bench entry {entry!r} lacks name/value/unit")
            print(f"  {entry['name']:<60} {entry['value']:>14.6g} {entry['unit']}", flush=True)
            results.append(entry)
        unknown = undeclared([e["name"] for e in entries], declared_figures(name))
        if unknown:
            problems.append(f"{name} wrote figures its FIGURES does not declare (add them there and to "
                            f"bench/{FIGURE_NAMES_FILE.name}): {unknown}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {len(results)} figures to {args.out}")
    from bench import budgets  # noqa: PLC0415

    lines, breaches = budgets.check(results, budgets.load())
    print(f"budgets ({budgets.BUDGETS_FILE.name}):")
    print("\n".join(lines) if lines else "  (no budgeted figure measured)")
    for breach in breaches:
        problems.append(f"budget breached: {breach}")
    for problem in problems:
        print(f"bench: {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
