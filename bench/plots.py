"""PNG figures of a bench run (matplotlib, no display needed)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_latency(variants: dict, path: Path) -> Path:
    """Histograms of sensor-to-command latency against the echo floor [us], per variant.

    ``variants`` maps a label to a latency result of :mod:`bench.latency`; where the raw
    latencies are not available (separate processes) their percentiles are drawn as lines.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(len(variants), 1, figsize=(9, 3.2 * len(variants)), squeeze=False)
    for ax, (label, result) in zip(axes[:, 0], variants.items(), strict=False):
        echo = np.asarray(result["samples"]["echo_s"]) * 1e6
        latency = result["samples"]["plant_round_trip_s"]
        latency = np.asarray(latency) * 1e6 if latency else np.empty(0)
        marks = [result[k][p] for k in ("plant_round_trip_us", "echo_us") for p in ("p50", "p99", "max")]
        values = np.concatenate([echo, latency, [m for m in marks if m is not None and np.isfinite(m)]])
        values = values[values > 0]
        low, high = (values.min(), values.max()) if len(values) else (1.0, 1e4)
        bins = np.geomspace(low * 0.9, high * 1.1, 120)
        ax.hist(echo, bins=bins, alpha=0.6, label=f"raw python-can echo (n={len(echo)})")
        if len(latency):
            ax.hist(latency, bins=bins, alpha=0.6, label=f"plant round trip (n={len(latency)})")
        for key, style in (("p50", "--"), ("p99", ":")):
            ax.axvline(result["plant_round_trip_us"][key], color="C1", linestyle=style, label=f"plant round trip {key}")
            ax.axvline(result["echo_us"][key], color="C0", linestyle=style, label=f"echo {key}")
        ax.set_xscale("log")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("time [us]")
        ax.set_ylabel("count")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_jitter(jitter: dict, path: Path) -> Path:
    """Share of ticks later than a given lateness (log scale), colour per rate, line per variant.

    ``jitter`` maps a variant to ``{rate_hz: result of bench.jitter.plant_loop}``.
    """
    plt = _pyplot()
    styles = ("-", "--", ":", "-.")
    fig, ax = plt.subplots(figsize=(9, 5.5))
    for v, (variant, runs) in enumerate(jitter.items()):
        for r, (rate, run) in enumerate(runs.items()):
            late = np.sort(np.asarray(run["samples"]["lateness_s"]) * 1e6)
            if not len(late):
                continue
            share = 1.0 - np.arange(len(late)) / len(late)
            ax.step(np.maximum(late, 1e-2), share, where="post", color=f"C{r}", linestyle=styles[v % len(styles)],
                    label=f"{int(rate) // 1000} kHz {variant}: p99 {run['late_p99_us']:.0f} us, "
                          f"misses {run['misses']}/{run['deadlines']}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tick lateness [us]")
    ax.set_ylabel("share of ticks at least this late")
    ax.set_title("plant loop alone on a virtual bus (sleep, then spin)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_soak(soak: dict, path: Path) -> Path:
    """Resident memory and cumulative plant misses over the soak."""
    plt = _pyplot()
    series = soak["series"]
    t = np.asarray(series.get("t_s", []), dtype=float)
    fig, (ax_mem, ax_miss) = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    ax_mem.plot(t, series.get("rss_mb", []), label="plant process" if soak["bus"] != "virtual" else "process")
    if "controller_rss_mb" in series:
        ax_mem.plot(t, series["controller_rss_mb"], label="controller process")
    ax_mem.set_ylabel("RSS [MiB]")
    ax_miss.plot(t, series.get("plant_misses", []), label="plant misses (overruns + skipped)")
    if "controller_misses" in series:
        ax_miss.plot(t, series["controller_misses"], label="controller misses")
    ax_miss.set_ylabel("cumulative misses")
    ax_miss.set_xlabel("time [s]")
    for ax in (ax_mem, ax_miss):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"soak, 1 kHz, {soak['bus']} bus")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
