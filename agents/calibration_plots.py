"""Plots of a calibration run: angles and reward per iteration (like Figs. 5.15, 5.18, 5.20) and
the pre-training returns (like Fig. 5.14). matplotlib with the Agg backend, PNG files."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_calibration(history, target, path: Path, title: str) -> None:
    """Static and dynamic angle with their target bands, the reward and the four parameters
    (scaled to their Table 5.2 range, as Fig. 5.15's bottom panel) against the iteration."""
    plt = _plt()
    it = np.array([s.iteration for s in history])
    fig, (ax, axr, axp) = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    for key, tgt, colour, label in (("static_deg", target.static_deg, "tab:blue", "static AoR"),
                                    ("dynamic_deg", target.dynamic_deg, "tab:orange", "dynamic AoR")):
        ax.plot(it, [getattr(s, key) for s in history], "o-", color=colour, ms=3, label=label)
        ax.axhspan(tgt - target.tolerance_deg, tgt + target.tolerance_deg, color=colour, alpha=0.15)
    ax.set_ylabel("angle (deg)")
    ax.legend()
    ax.set_title(f"{title}: MORL-A2C calibration")
    axr.plot(it, [s.reward for s in history], "k.-")
    axr.set_ylabel("reward")
    scale = {"cof": 1.0, "cor": 1.0, "corf": 1.0, "cohesion_j_m3": 1e5}  # Table 5.2's upper ends
    for name, top in scale.items():
        vals = [s.params.get(name, np.nan) / top for s in history]
        axp.plot(it, vals, ".-", ms=3, label=name if top == 1.0 else f"{name} / 1e5")
    axp.set_ylabel("parameter")
    axp.set_xlabel("iteration")
    axp.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_pretraining(returns, path: Path, title: str) -> None:
    """Episode returns of the pre-training and their moving mean."""
    plt = _plt()
    r = np.asarray(returns, dtype=float)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(r, lw=0.5, alpha=0.5, label="episode return")
    if len(r) >= 20:
        ax.plot(np.arange(19, len(r)), np.convolve(r, np.ones(20) / 20, "valid"), label="mean of 20")
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.set_title(f"{title}: pre-training on the proxy table")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def history_from_log(path: Path) -> list:
    """The iterations printed by ``cosim calibrate`` (its log), as ``agents.calibration.Step``s:
    the plots of a run that was cut before it wrote its results."""
    import re

    from agents.calibration import Step

    pat = re.compile(r"iter\s+(\d+)\s+COF ([\d.]+) COR ([\d.]+) CORF ([\d.]+) coh\s+([\d.]+)"
                     r"\s+static\s+([-\d.]+)\s+dynamic\s+([-\d.]+)\s+reward ([-+\d.]+)\s+evals (\d+)(.*)")
    steps = []
    for line in Path(path).read_text().splitlines():
        m = pat.match(line.strip())
        if m:
            g = m.groups()
            params = dict(zip(("cof", "cor", "corf", "cohesion_j_m3"), map(float, g[1:5]), strict=True))
            steps.append(Step(int(g[0]), params, float(g[5]), float(g[6]), float(g[7]), int(g[8]),
                              "off the grid" not in g[9] and "(cached)" not in g[9]))
    return steps
