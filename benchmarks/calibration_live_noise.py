"""The scatter of the live reading at every state of a live evaluation cache, from the readings
each row keeps (no DEM run): the drum's 200 snapshots give the temporal scatter of the 4 s mean
(batch means of 1 s windows, scaled by sqrt(1/4)); the two heaps give the single-heap scatter
(|h0 - h1| / sqrt(2)), pooled over states. Ends with one BENCH line.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np


def state_noise(row: dict, window: int = 50) -> tuple[float, float]:
    """(sd of the dynamic reading's mean from its own snapshots, single-heap static difference / sqrt 2)."""
    rd = row["readings"]
    snaps = np.asarray(rd.get("dynamic_faces_snapshots", []), dtype=float)
    dyn = math.nan
    if len(snaps) >= 2 * window:
        means = [np.mean(snaps[i:i + window]) for i in range(0, len(snaps) - window + 1, window)]
        dyn = float(np.std(means, ddof=1) / math.sqrt(len(means)))
    heaps = rd.get("static_outline_heaps", [])
    stat = abs(heaps[0] - heaps[1]) / math.sqrt(2.0) if len(heaps) == 2 else math.nan
    return dyn, stat


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("cache", type=Path)
    ap.add_argument("--flowing", type=float, default=60.0, help="only states read below this (deg): heaps "
                    "that flowed")
    args = ap.parse_args()
    rows = [json.loads(line) for line in args.cache.read_text().splitlines()]
    rows = [r for r in rows if "params" in r]
    dyn, stat = [], []
    for r in rows:
        d, s = state_noise(r)
        p = r["params"]
        print(f"COF {p['cof']:.1f} COR {p['cor']:.1f} CORF {p['corf']:.1f} coh {p['cohesion_j_m3']:6.0f}: "
              f"{r['static_deg']:6.2f} / {r['dynamic_deg']:6.2f} deg; sd of the drum's mean {d:.2f}, "
              f"heap difference / sqrt 2 {s:.2f}, {r['wall_s']:.0f} s")
        if r["static_deg"] < args.flowing and r["dynamic_deg"] < args.flowing:
            dyn.append(d)
            stat.append(s)
    dyn_rms = float(np.sqrt(np.nanmean(np.square(dyn)))) if dyn else math.nan
    heap_rms = float(np.sqrt(np.nanmean(np.square(stat)))) if stat else math.nan
    print(f"{len(rows)} states, {len(dyn)} below {args.flowing} deg: the drum's 4 s mean scatters by "
          f"{dyn_rms:.2f} deg (rms over states); one heap by {heap_rms:.2f} deg, the mean of two by "
          f"{heap_rms / math.sqrt(2):.2f}")
    print(f"BENCH states={len(rows)} flowing={len(dyn)} sd_dynamic_mean={dyn_rms:.2f} "
          f"sd_one_heap={heap_rms:.2f} sd_static_mean2={heap_rms / math.sqrt(2):.2f}")


if __name__ == "__main__":
    main()
