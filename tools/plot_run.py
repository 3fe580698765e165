#!/usr/bin/env python3
"""Plots a flume-twin run file: side views of three snapshots and the barrier load.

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


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
