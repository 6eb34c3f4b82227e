"""Benchmarks of the shared model library (listed in ``bench.__main__.BENCH_MODULES``).

* AVR cost: ``bench/c/avr_models_bench.c`` is built for the ATmega2560 with the firmware's -Os and
  run in libsimavr (``bench/c/simavr_cycles.c``, through ``bench.simavr``), which counts the CPU
  cycles of each call.
* Host throughput of the numpy API (C loops through cffi), by process timers.
"""

from __future__ import annotations

import time

import numpy as np

from bench import simavr
from bench.simavr import BUILD

F_CPU_HZ = 16_000_000
MODEL_SOURCES = ["tsa_kin.c", "manipulator.c", "dynamics.c", "status.c"]

# id written by avr_models_bench.c -> what it times
AVR_CALLS: dict[int, str] = {
    2: "tsa_kin_turns_from_contraction (r = r0)",
    3: "tsa_kin_turns_from_contraction (variable r)",
    4: "tsa_kin_contraction_from_turns (r = r0)",
    5: "tsa_kin_contraction_from_turns (variable r, exact fixed point)",
    6: "tsa_kin_recursive_update (2.6)",
    7: "tsa_kin_jacobian",
    8: "tsa_manip_inverse3 (three motors' turns)",
    9: "tsa_manip_forward3",
    10: "tsa_reduced_deriv (2.35)",
    11: "tsa_rk4_step of (2.35)",
    12: "tsa_compliant_kinetostatic (4.1)-(4.2)",
    13: "tsa_manip_inverse3_turns (the device's prepared inverse)",
}


def avr_cycles() -> dict[int, int]:
    """Cycles per call id, measured in simavr."""
    elf = simavr.build_avr_program("bench/c/avr_models_bench.c", MODEL_SOURCES, BUILD / "avr_models_bench.elf")
    return simavr.run_in_simavr(elf).last


def _per_element(fn, n: int, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best / n


def run() -> list[dict]:
    from tsactl import models

    results: list[dict] = []
    cycles = avr_cycles()
    for call_id, name in AVR_CALLS.items():
        if call_id in cycles:
            results.append({"name": f"avr {name}", "value": cycles[call_id], "unit": "cycles"})
            results.append({"name": f"avr {name} at 16 MHz", "value": cycles[call_id] / F_CPU_HZ * 1e6, "unit": "us"})
    n = 200_000
    turns = np.linspace(0, 40, n)
    results.append({"name": "host models.contraction per element",
                    "value": 1e9 * _per_element(lambda: models.contraction(turns), n), "unit": "ns"})
    beta = np.linspace(0, 1.5, n)
    alpha = np.linspace(-0.5, 5.7, n)
    results.append({"name": "host models.three_tsa_inverse per element",
                    "value": 1e9 * _per_element(lambda: models.three_tsa_inverse(beta, alpha), n), "unit": "ns"})
    volts = np.full(n, 6.0)
    x0 = np.array([3 * 2 * np.pi, 0.0])
    results.append({"name": "host models.reduced_simulate per RK4 step",
                    "value": 1e9 * _per_element(lambda: models.reduced_simulate(x0, volts, 1e-4), n), "unit": "ns"})
    return results


#: the names run() writes (bench/figure_names.txt lists those of every module)
FIGURES: tuple[str, ...] = (
    *(f"avr {name}{suffix}" for name in AVR_CALLS.values() for suffix in ("", " at 16 MHz")),
    "host models.contraction per element",
    "host models.three_tsa_inverse per element",
    "host models.reduced_simulate per RK4 step",
)
