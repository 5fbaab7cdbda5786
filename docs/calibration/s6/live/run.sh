#!/bin/bash
# live starts of session 6 from the frozen worktree /work/calib6 (main at 7090bba)
cd /work/calib6
export PYTHONPATH=/work/calib6 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1
FIRST=$1; N=$2; shift 2
exec /work/main/.venv/bin/python benchmarks/calibration_vs_baselines.py --live --material plastic_granulate \
  --budget 30 --methods morl_model --pretrain-episodes 1000 --first $FIRST --starts $N \
  --out results/s6live/morl_$FIRST --cache-dir results/calibration_cache --serial-scenes "$@"
