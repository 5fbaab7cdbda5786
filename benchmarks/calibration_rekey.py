"""Re-key a live evaluation cache to the engine of this checkout, after a bitwise check.

The cache of agents.calibration_live is keyed by a hash of the dem/ sources: an engine commit that
changes no result (every DEM commit of sessions 4-5 is checked bitwise against the serial kernels)
still gets a new key, and the old evaluations would be simulated again. This script re-runs a few
states of the old cache with the engine imported here (fresh scenes, nothing read from the old
file), compares both angles EXACTLY (float equality, printed with repr), and only if every one is
equal copies the old rows into the cache file of the current key (each row marked
``rekeyed_from``). A state that differs refuses the re-key and says which.

    python benchmarks/calibration_rekey.py \
        --old docs/calibration/s4/live/evals_plastic_granulate_37e540110ec0.jsonl

Ends with one line: BENCH rekey_checked=... rekey_equal=... rekeyed_rows=... old_key=... new_key=...
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import agents.calibration_live  # noqa: F401  (first: the engine's version as imported)
from agents.calibration_live import LiveEvaluator, _key

sys.path.insert(0, str(Path(__file__).parent))
from calibration_vs_baselines import _scenes_live  # noqa: E402

KNOWN = ({"cof": 0.1, "cor": 0.3, "corf": 0.4, "cohesion_j_m3": 0.0},
         {"cof": 0.1, "cor": 0.5, "corf": 0.3, "cohesion_j_m3": 0.0})
"""Plastic granulate's two states in tolerance (section 0 of docs/calibration.md): the default check."""


def _rows(path: Path) -> list[dict]:
    return [r for r in (json.loads(line) for line in path.read_text().splitlines()) if "params" in r]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", type=Path, required=True, help="the cache file to re-key (JSON lines)")
    ap.add_argument("--material", default="plastic_granulate")
    ap.add_argument("--cache-dir", type=Path, default=Path("results/calibration_cache"))
    ap.add_argument("--check", type=int, default=len(KNOWN), help="how many states to re-simulate")
    args = ap.parse_args()
    old = _rows(args.old)
    by_key = {_key(r["params"]): r for r in old}
    picks = [by_key[_key(p)] for p in KNOWN if _key(p) in by_key][:args.check]
    picks += [r for r in old if r not in picks][:max(0, args.check - len(picks))]
    live = _scenes_live(args.material, args.cache_dir)
    new_path = live.path
    print(f"old cache {args.old} ({len(old)} rows); this engine's cache {new_path}", flush=True)
    fresh = LiveEvaluator(live.static, live.drum, args.cache_dir, use_cache=False)
    equal = 0
    for r in picks:
        t0, c0 = time.perf_counter(), time.process_time()
        s, d = fresh(r["params"])
        same = s == r["static_deg"] and d == r["dynamic_deg"]
        equal += same
        print(f"{r['params']}: old {r['static_deg']!r} / {r['dynamic_deg']!r}, this engine {s!r} / {d!r}: "
              f"{'bitwise equal' if same else 'DIFFERENT'} ({time.perf_counter() - t0:.1f} s wall, "
              f"{time.process_time() - c0:.1f} s CPU)", flush=True)
    copied = 0
    if equal == len(picks) and picks:
        have = {_key(r["params"]) for r in _rows(new_path)}
        with open(new_path, "a") as fh:
            for r in old:
                if _key(r["params"]) not in have:
                    have.add(_key(r["params"]))
                    fh.write(json.dumps({**r, "rekeyed_from": args.old.stem.rsplit("_", 1)[-1]}) + "\n")
                    copied += 1
        print(f"re-keyed: {copied} rows of {args.old} copied into {new_path}")
    else:
        print(f"NOT re-keyed: {len(picks) - equal} of {len(picks)} states differ on this engine; its "
              f"evaluations must be simulated afresh (the cache {new_path} keeps only its own)")
    print(f"BENCH rekey_checked={len(picks)} rekey_equal={equal} rekeyed_rows={copied} "
          f"old_key={args.old.stem.rsplit('_', 1)[-1]} new_key={live.key}")


if __name__ == "__main__":
    main()
