#!/usr/bin/env bash
# The slice against its complete brute force, with and without sub-cell draws, in one GPU call:
#
#     bash benchmarks/refine_slice_call.sh OUTDIR
#
# 1. the slice's brute-force fine map (all 112,896 cells, MJX warp; the first warp kernel build
#    happens here unless ~/.cache/warp has it);
# 2. the slice refined adaptively with 1, 2 and 4 draws per cell (CONFIGS), the same simulator;
# 3. the curves (each map against the brute force), on the host's CPU.
# OUTDIR gets log.txt, refine_slice_brute.json, refine_slice_adaptive.json, refine_slice.json and
# the adaptive stores (stores.tar.gz, without the brute force's chunks: fine_codes.npy holds them).
# SIM, TINY, BATCH_SLICE and BATCH_BRUTE as in refine_gpu_call.sh, e.g. the CPU check
#
#     TINY=--tiny SIM='--sim native --workers 2' BATCH_SLICE=64 BATCH_BRUTE=64 \
#         bash benchmarks/refine_slice_call.sh /tmp/call
set -u -o pipefail
OUT=${1:?usage: bash benchmarks/refine_slice_call.sh OUTDIR}
WORK=${WORK:-/tmp/refine_slice_call}
BATCH_SLICE=${BATCH_SLICE:-8192}
BATCH_BRUTE=${BATCH_BRUTE:-28224}
SIM=${SIM:---sim mjx --impl warp}
TINY=${TINY:-}
CONFIGS=${CONFIGS:-k1:2:1,k2:2:2,k4:2:4}
mkdir -p "$OUT" "$WORK"
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=${XLA_PYTHON_CLIENT_PREALLOCATE:-false}
SECONDS=0
stamp() { echo "[refine_slice_call +${SECONDS}s] $*"; }
{
  stamp "1. brute-force slice"
  timeout -s INT -k 15 300 python benchmarks/refine_slice_brute.py $SIM $TINY \
    --batch-size "$BATCH_BRUTE" --cache "$WORK/slice" --budget-s 240
  stamp "1. done (rc $?)"
  cp "$WORK/slice/fine.json" "$OUT/refine_slice_brute.json" 2>/dev/null
  cp "$WORK/slice/fine_codes.npy" "$OUT/" 2>/dev/null
  stamp "2. adaptive slice: $CONFIGS"
  timeout -s INT -k 15 240 python benchmarks/refine_slice.py $SIM $TINY \
    --batch-size "$BATCH_SLICE" --cache "$WORK/slice" --configs "$CONFIGS" --budget-s 200 \
    --out "$OUT/refine_slice_adaptive.json"
  stamp "2. done (rc $?)"
  stamp "3. evaluation"
  cp "$OUT/refine_slice_adaptive.json" "$OUT/refine_slice.json" 2>/dev/null
  JAX_PLATFORMS=cpu timeout -k 5 90 python benchmarks/refine_slice.py --evaluate-only $TINY \
    --cache "$WORK/slice" --configs "$CONFIGS" --out "$OUT/refine_slice.json"
  stamp "3. done (rc $?)"
  tar -czf "$OUT/stores.tar.gz" -C "$WORK" --exclude='slice/chunks' slice 2>&1
  ls -la "$OUT"
  stamp "end"
} 2>&1 | tee "$OUT/log.txt"
