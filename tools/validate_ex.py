#!/usr/bin/env python3
"""Compares flume-twin runs of the EX set-up with the independent LIGGGHTS runs EX and EX2.

Usage: validate_ex.py REF_DIR1 REF_DIR2 -- RUN1.h5 RUN2.h5 ... [--json OUT.json] [--check]

Each REF_DIR holds reference-probes.csv (../shared/lab-examples/EX, EX2). Each run file must have
been made with `flume run data/scenes/ex.toml --instruments .../EX/test.toml --seed N`.

Front arrival at a cell: the first sample from which the cell stays covered (at least one grain
centre over its window) for 5 ms, so a lone bouncing grain ahead of the flow does not count.
Arrival errors are |mean of our seeds - mean of EX and EX2| in % of the reference travel time
from release. Laser: the mean height of the top grain centre while the flow passes (from the
sustained arrival at the laser to the end), averaged over the runs. Spread: the sample standard
deviation of the arrivals at a cell (for EX and EX2, |EX - EX2| / sqrt 2), in % of the reference
travel time, RMS over the cells.

--check exits 1 unless the issue's criteria hold: arrival RMS <= 5 %, no cell over 8 %, laser
means within 3 mm, and our spread within a factor 2 of LIGGGHTS'.
"""
import csv
import json
import math
import sys

import h5py
import numpy as np

HOLD_S = 0.005


def sustained_arrival(t, covered):
    need = int(round(HOLD_S / (t[1] - t[0])))
    run = 0
    for i, c in enumerate(covered):
        run = run + 1 if c else 0
        if run >= need:
            return t[i + 1 - run]
    return math.nan


def passing_mean_mm(t, top, arrival):
    sel = (t >= arrival) & ~np.isnan(top)
    return 1e3 * float(np.mean(top[sel])) if sel.any() else math.nan


def read_reference(folder):
    with open(f"{folder}/reference-probes.csv") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], rows[1:]
    t = np.array([float(r[0]) for r in body])
    cols = {h: np.array([float(r[i]) if r[i] != "" else math.nan for r in body]) for i, h in enumerate(head)}
    cells = {h[:-7]: cols[h] > 0 for h in head if h.endswith("_grains")}
    lasers = {h[:-6]: cols[h] for h in head if h.endswith("_top_m")}
    return t, cells, lasers


def read_run(path):
    with h5py.File(path, "r") as f:
        g = f["instruments"]  # the ground truth beside each emulated instrument (data/FORMAT.md)
        kind = {k: str(g[k].attrs["kind"], "utf-8") if isinstance(g[k].attrs["kind"], bytes) else g[k].attrs["kind"]
                for k in g}
        t = next(g[k]["time_s"][:] for k in g)
        cells = {k: g[k]["truth/count"][:] > 0 for k in g if kind[k] == "photo"}
        lasers = {k: g[k]["truth/top_centre_m"][:] for k in g if kind[k] == "laser"}
    return t, cells, lasers


def summarise(sets):
    """Arrival per cell and passing depth per laser for each (t, cells, lasers)."""
    out = []
    for t, cells, lasers in sets:
        arr = {c: sustained_arrival(t, v) for c, v in cells.items()}
        dep = {}
        for l, top in lasers.items():
            dep[l] = top, t
        out.append((arr, dep))
    return out


def main(argv):
    if "--" not in argv:
        sys.exit(__doc__)
    json_out = None
    check = "--check" in argv
    argv = [a for a in argv if a != "--check"]
    if "--json" in argv:
        i = argv.index("--json")
        json_out = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    sep = argv.index("--")
    refs = [read_reference(d) for d in argv[:sep]]
    runs = [read_run(p) for p in argv[sep + 1:]]
    cells = sorted(refs[0][1])
    lasers = sorted(refs[0][2])
    ref_arr = {c: [sustained_arrival(r[0], r[1][c]) for r in refs] for c in cells}
    run_arr = {c: [sustained_arrival(r[0], r[1][c]) for r in runs] for c in cells}

    # The laser window opens at the front's arrival under the laser (5 ms sustained occupancy).
    def depth(sets, l):
        vals = []
        for t, _, las in sets:
            top = las[l]
            arrival = sustained_arrival(t, ~np.isnan(top))
            vals.append(passing_mean_mm(t, top, arrival))
        return vals

    report = {"cells": {}, "lasers": {}, "runs": len(runs)}
    print(f"{'cell':5} {'EX':>7} {'EX2':>7} {'ref':>7} {'ours':>7} {'err %':>6} {'ref std %':>10} {'our std %':>10}")
    errs = []
    for c in cells:
        ref = float(np.mean(ref_arr[c]))
        ours = float(np.mean(run_arr[c]))
        err = 100 * abs(ours - ref) / ref
        ref_spread = 100 * float(np.std(ref_arr[c], ddof=1)) / ref
        our_spread = 100 * float(np.std(run_arr[c], ddof=1)) / ref if len(runs) > 1 else 0.0
        errs.append(err)
        report["cells"][c] = {"reference_s": ref_arr[c], "ours_s": run_arr[c], "error_pct": err,
                              "reference_spread_pct": ref_spread, "our_spread_pct": our_spread}
        print(f"{c:5} {ref_arr[c][0]:7.4f} {ref_arr[c][1]:7.4f} {ref:7.4f} {ours:7.4f} {err:6.2f} {ref_spread:10.2f} "
              f"{our_spread:10.2f}")
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    report["arrival_error_rms_pct"] = rms
    report["arrival_error_max_pct"] = max(errs)
    ref_spreads = [report["cells"][c]["reference_spread_pct"] for c in cells]
    our_spreads = [report["cells"][c]["our_spread_pct"] for c in cells]
    report["reference_spread_rms_pct"] = math.sqrt(np.mean(np.square(ref_spreads)))
    report["our_spread_rms_pct"] = math.sqrt(np.mean(np.square(our_spreads)))
    print(f"arrival error: RMS {rms:.2f} %, max {max(errs):.2f} % over {len(cells)} cells, {len(runs)} seeds")
    print(f"seed-to-seed standard deviation, RMS over cells: ours {report['our_spread_rms_pct']:.2f} %, "
          f"EX vs EX2 {report['reference_spread_rms_pct']:.2f} %")
    for l in lasers:
        ref = depth(refs, l)
        ours = depth(runs, l)
        diff = float(np.mean(ours) - np.mean(ref))
        report["lasers"][l] = {"reference_mm": ref, "ours_mm": ours, "difference_mm": diff}
        print(f"laser {l}: mean top centre while the flow passes: EX {ref[0]:.1f} / EX2 {ref[1]:.1f} mm, "
              f"ours {np.mean(ours):.1f} mm ({', '.join(f'{v:.1f}' for v in ours)}), difference {diff:+.1f} mm")
    if json_out:
        with open(json_out, "w") as f:
            json.dump(report, f, indent=1)
    if check:
        ratio = report["our_spread_rms_pct"] / report["reference_spread_rms_pct"]
        failures = []
        if rms > 5:
            failures.append(f"arrival RMS {rms:.2f} % > 5 %")
        if max(errs) > 8:
            failures.append(f"a cell is off by {max(errs):.2f} % > 8 %")
        for l, v in report["lasers"].items():
            if abs(v["difference_mm"]) > 3:
                failures.append(f"laser {l} differs by {v['difference_mm']:+.1f} mm")
        if not 0.5 <= ratio <= 2:
            failures.append(f"our spread is {ratio:.2f} x LIGGGHTS'")
        print("check:", "FAILED: " + "; ".join(failures) if failures else "passed")
        sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main(sys.argv[1:])
