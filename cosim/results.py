"""The results folder of a run: results/<scenario>/<timestamp>/ with series, scenario, run.json, plot.png."""

from __future__ import annotations

import json
import platform
import sys
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np

from cosim.master import RunSummary
from cosim.recorders import read_series

_VERSIONED = ("dem-cosim", "numpy", "fmpy", "pythonfmu", "pythonfmu3", "eclipse-zenoh", "python-snap7",
              "asyncua", "h5py", "pydantic")


def new_run_dir(root: Path, scenario_name: str) -> Path:
    """A fresh results/<scenario>/<UTC timestamp>/ folder (suffixed if two runs start in one second)."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    base = Path(root) / scenario_name / stamp
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{stamp}-{n}")
    path.mkdir(parents=True)
    return path


def versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def write_run_json(run_dir: Path, scenario_file: Path, summary: RunSummary | None,
                   status: str, error: str | None = None, series: str | None = None) -> Path:
    """run.json: what ran, with which versions, how long, how fast, and how it ended."""
    info = {
        "scenario_file": str(scenario_file),
        "status": status,
        "error": error,
        "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": versions(),
        "series": series,
    }
    if summary is not None:
        info.update(steps=summary.steps, sim_time_s=summary.sim_time_s, wall_time_s=summary.wall_time_s,
                    steps_per_s=summary.steps_per_s, real_time_factor=summary.real_time_factor)
    path = Path(run_dir) / "run.json"
    path.write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    return path


def find_series(path: Path) -> Path:
    """The time series file of a run folder (or the file itself)."""
    path = Path(path)
    if path.is_file():
        return path
    for name in ("timeseries.csv", "timeseries.h5"):
        if (path / name).is_file():
            return path / name
    raise FileNotFoundError(f"{path}: no timeseries.csv or timeseries.h5 here; give a run folder "
                            "results/<scenario>/<timestamp>/ or the series file")


def _event_times(scenario_yaml: Path) -> list[tuple[float, str]]:
    """(time in s, label) of the events of the scenario as run, if it is next to the series."""
    if not scenario_yaml.is_file():
        return []
    import yaml

    try:
        events = (yaml.safe_load(scenario_yaml.read_text(encoding="utf-8")) or {}).get("events") or []
        return [(float(e["time"]), f"{e['action']} {e['variable']}") for e in events]
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        return []  # a hand-edited scenario.yaml must not stop the plot


def plot_panels(columns: list[str]) -> list[tuple[str, list[int]]]:
    """(label, column indices) per panel: one per scalar, one per array (its ``name[k]`` columns)."""
    panels: list[tuple[str, list[int]]] = []
    for j, name in enumerate(columns[1:], start=1):
        base, bracket, _ = name.partition("[")
        if bracket and name.endswith("]") and panels and panels[-1][0] == f"{base}[]":
            panels[-1][1].append(j)
        else:
            panels.append((f"{base}[]" if bracket and name.endswith("]") else name, [j]))
    return panels


def plot(series_path: Path, out: Path | None = None, max_panels: int = 8) -> Path:
    """Plot every recorded variable against time into a PNG (one panel per variable)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series_path = find_series(series_path)
    columns, data = read_series(series_path)
    names = plot_panels(columns)[:max_panels]
    out = Path(out) if out is not None else series_path.parent / "plot.png"
    fig, axes = plt.subplots(max(1, len(names)), 1, sharex=True, squeeze=False,
                             figsize=(8, 1.8 + 1.6 * max(1, len(names))))
    events = _event_times(series_path.parent / "scenario.yaml")
    for ax, (name, js) in zip(axes[:, 0], names, strict=False):
        if len(js) == 1:
            ax.plot(data[:, 0], data[:, js[0]], lw=1.2)
        else:  # an array: index over time, coloured by value
            mesh = ax.pcolormesh(data[:, 0], np.arange(len(js)), data[:, js].T, shading="nearest")
            fig.colorbar(mesh, ax=ax, pad=0.01)
        for t_s, label in events:
            ax.axvline(t_s, color="0.5", ls="--", lw=0.8)
            if ax is axes[0, 0]:
                ax.annotate(label, (t_s, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                            color="0.4", rotation=90, ha="right", va="top")
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(series_path.parent.parent.name + " / " + series_path.parent.name, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
