#!/usr/bin/env python3
"""Plots a flume-twin run file: side views of three snapshots and the barrier load (OUT.png) and,
when the run has instruments, their signals beside the ground truth (OUT-signals.png).

Usage: plot_run.py RUN.h5 OUT.png   (needs Debian's python3-h5py and python3-matplotlib)
"""
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def main(run_path, png_path):
    with h5py.File(run_path, "r") as f:
        snaps = sorted(f["snapshots"].keys())
        base_lo, base_hi = f["model/walls/lo_m"][0], f["model/walls/hi_m"][0]  # wall 0 is the base
        picks = [snaps[0], snaps[len(snaps) // 2], snaps[-1]]
        fig, ax = plt.subplots(4, 1, figsize=(10, 9))
        for a, name in zip(ax[:3], picks):
            g = f["snapshots"][name]
            x = g["position_m"][:]
            a.scatter(x[:, 0], x[:, 2], s=0.5, c=g["radius_m"][:], cmap="viridis")
            a.set_title(f"side view, t = {g.attrs['time_s']:.2f} s")
            a.set_xlabel("x along the channel [m]")
            a.set_ylabel("z [m]")
            a.set_xlim(base_lo[0] + 0.1, base_hi[0])  # the base box starts 0.1 m behind the back wall
        b = f["series/barrier"]
        ax[3].plot(b["time_s"][:], b["force_normal_n"][:], lw=0.4, label="total")
        ax[3].plot(b["time_s"][:], b["force_dynamic_n"][:], lw=0.4, label="dynamic (grains >= 0.1 m/s)")
        ax[3].set_xlabel("time since release [s]")
        ax[3].set_ylabel("barrier load [N]")
        ax[3].legend()
        fig.tight_layout()
        fig.savefig(png_path, dpi=90)
        if "instruments" in f:
            plot_signals(f["instruments"], png_path.removesuffix(".png") + "-signals.png")


def text(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def plot_signals(inst, png_path):
    """Photo cells (V), lasers (depth, mm) and load cells (N), each emulated signal over its truth."""
    kinds = {k: text(inst[k].attrs["kind"]) for k in inst}
    rows = [kind for kind in ("photo", "laser", "load") if kind in kinds.values()]
    fig, ax = plt.subplots(len(rows), 1, figsize=(10, 3 * len(rows)), squeeze=False)
    for a, kind in zip(ax[:, 0], rows):
        for k in sorted(k for k in inst if kinds[k] == kind):
            g = inst[k]
            t = g["time_s"][:]
            if kind == "photo":
                line, = a.plot(t, g["values"][:], lw=0.6, label=f"{k} (x = {g.attrs['x_m']:.2f} m)")
                front = g["truth"].attrs["front_arrival_s"]
                if front == front:  # not NaN
                    a.axvline(front, color=line.get_color(), ls=":", lw=0.8)
                a.set_ylabel("photo cell [V]")
                a.set_title("photo cells: emulated voltage; dotted, the true front over each cell")
            elif kind == "laser":
                line, = a.plot(t, g["depth_mm"][:], lw=0.6, label=f"{k} depth (x = {g.attrs['x_m']:.2f} m)")
                a.plot(t, 1e3 * g["truth/surface_m"][:], color=line.get_color(), lw=0.6, ls="--", alpha=0.6,
                       label=f"{k} true surface")
                a.set_ylabel("flow depth [mm]")
                a.set_title("laser gauges: emulated depth (resolution, update rate, noise) and the true surface")
            else:
                a.plot(t, g["values"][:], lw=0.4, label=f"{k} load cell")
                a.plot(t, g["truth/force_normal_n"][:], lw=0.6, label=f"{k} true barrier load")
                a.set_ylabel("barrier load [N]")
                a.set_title("barrier load cell")
        a.set_xlabel("time since release [s]")
        a.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(png_path, dpi=90)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
