"""Fresh-process measurements for ``bench_kernel.py``: import time, first call after import, peak RSS growth.

Run by the benchmark in a new interpreter each time (never imported by it); prints one JSON object.

``--mode first-call``:
    ``import_ms`` (``import polycheck.checking, .predictions, .plans``, numba included; the kernels load on
    the first call), ``build_ms`` (``Predictions`` + ``EgoPlans`` from the npz arrays), ``first_call_ms`` and
    ``second_call_ms`` of ``check(times=None, clearance=False, pairs=True)`` (the first loads the cached JIT
    code), the first call's ``timing_ms``, and ``first_call_growth_kib``: peak RSS growth over the first call
    (JIT code included).
``--mode rss --config NAME``:
    the peak RSS growth of one S2 call of one configuration, its JIT code already loaded: the configuration
    is first run on a one-plan, one-actor subset (same dtypes, so the same compiled specialisations), then
    the high-water mark is reset (``/proc/self/clear_refs`` ← 5) and the full call made:
    ``growth_kib = VmHWM after − VmRSS before``. One configuration per process, so that no earlier call has
    left heap pages resident.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

CONFIGS: dict[str, dict[str, Any]] = {
    "pairs=True, clearance=False": {"clearance": False, "pairs": True},
    "pairs=False, clearance=False": {"clearance": False, "pairs": False},
    "pairs=True, clearance=True": {"clearance": True, "pairs": True},
    "probability=True": {"clearance": False, "pairs": True, "probability": True},
}


def _status() -> dict[str, int]:
    out: dict[str, int] = {}
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith(("VmRSS:", "VmHWM:")):
                key, value = line.split(":")
                out[key] = int(value.split()[0])
    return out


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as handle:
            handle.write("5")
        return True
    except OSError:
        return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scene", required=True)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--mode", choices=("first-call", "rss"), default="first-call")
    parser.add_argument("--config", choices=tuple(CONFIGS), default="pairs=True, clearance=False")
    args = parser.parse_args()
    # polycheck.runtime.quiet_idle_threads(), spelled out: importing it would import polycheck before the
    # import below is timed
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

    import numpy as np

    rss_start = _status()["VmRSS"]
    t0 = time.perf_counter()
    from polycheck.checking import check
    from polycheck.plans import EgoPlans
    from polycheck.predictions import Predictions

    import_ms = 1e3 * (time.perf_counter() - t0)
    data = np.load(args.scene)
    t1 = time.perf_counter()
    kwargs = {}
    if "log_scale" in data.files:
        kwargs = {"log_scale": data["log_scale"], "scale_frame": data["scale_frame"]}
    pred = Predictions(data["mean"], data["prob"], data["extent"], float(data["horizon"]), **kwargs)
    plans = EgoPlans.from_waypoints(
        data["ego_times"], data["ego_poses"], data["ego_extent"], float(data["ref_offset"])
    )
    build_ms = 1e3 * (time.perf_counter() - t1)
    out: dict[str, Any] = {
        "mode": args.mode,
        "threads": args.threads,
        "rss_start_kib": rss_start,
        "import_ms": import_ms,
        "build_ms": build_ms,
    }
    if args.mode == "first-call":
        before = _status()
        t2 = time.perf_counter()
        first = check(pred, plans, threads=args.threads, **CONFIGS["pairs=True, clearance=False"])
        out["first_call_ms"] = 1e3 * (time.perf_counter() - t2)
        after = _status()
        t3 = time.perf_counter()
        check(pred, plans, threads=args.threads, **CONFIGS["pairs=True, clearance=False"])
        out["second_call_ms"] = 1e3 * (time.perf_counter() - t3)
        out["first_call_timing_ms"] = first.timing_ms
        out["rss_before_kib"] = before["VmRSS"]
        out["first_call_growth_kib"] = after["VmHWM"] - before["VmRSS"]
    else:
        cfg = CONFIGS[args.config]
        out["config"] = args.config
        check(pred.select([0]), plans.select([0]), threads=args.threads, **cfg)
        before = _status()
        out["peak_reset"] = _reset_peak()
        t2 = time.perf_counter()
        check(pred, plans, threads=args.threads, **cfg)
        out["call_ms"] = 1e3 * (time.perf_counter() - t2)
        after = _status()
        out["rss_before_kib"] = before["VmRSS"]
        out["hwm_after_kib"] = after["VmHWM"]
        out["growth_kib"] = after["VmHWM"] - before["VmRSS"]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
