#!/bin/bash
# replay one start from the committed cache alone (no DEM run): --cache-only
cd /work/calib6
export PYTHONPATH=/work/calib6 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1
FIRST=$1; N=$2; CACHE=$3
exec /work/main/.venv/bin/python benchmarks/calibration_vs_baselines.py --live --material plastic_granulate \
  --budget 30 --methods morl_model --pretrain-episodes 1000 --first $FIRST --starts $N \
  --out results/s6live/replay_$FIRST --cache-dir $CACHE --serial-scenes --cache-only
