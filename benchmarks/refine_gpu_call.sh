#!/usr/bin/env bash
# Adaptive maps on one GPU in one call of under 8 minutes, run from the repository root:
#
#     bash benchmarks/refine_gpu_call.sh OUTDIR
#
# 1. the slice refined adaptively (MJX warp; the first warp kernel build happens here);
# 2. the slice's brute-force fine map (the same simulator), in random order until its budget;
# 3. the slice's curve (adaptive against brute force), on the host's CPU;
# 4. the default 6-D grid refined two levels within the time left.
# Each step writes its raw JSON to OUTDIR as soon as it ends; the stores are tarred into OUTDIR at
# the end. OUTDIR then holds at most 7 files: env.txt, log.txt, refine_slice_adaptive.json,
# refine_slice_brute.json, refine_slice.json, refine_gpu.json, stores.tar.gz. The figure and the
# BENCHMARKS.md numbers are redrawn from them alone:
#
#     python benchmarks/refine_slice.py --redraw OUTDIR/refine_slice.json --figure docs/refine_slice.png
#
# TOTAL_S (default 450) is the whole call's wall budget in seconds; WORK (default
# /tmp/refine_gpu_call) holds the stores while it runs; the batch sizes are BATCH_SLICE (8192: the
# adaptive levels are small), BATCH_BRUTE (28224: the 112,896 fine cells in 4 batches) and
# BATCH_6D (32768); SIM and SIM_6D the simulator options of the slice scripts and of
# refine_gpu.py (MJX warp), TINY=--tiny the small grids of a CPU check, e.g.
#
#     TINY=--tiny SIM='--sim native --workers 2' SIM_6D='--backend native' BATCH_SLICE=64 \
#         BATCH_BRUTE=64 BATCH_6D=64 TOTAL_S=300 bash benchmarks/refine_gpu_call.sh /tmp/call
set -u -o pipefail
OUT=${1:?usage: bash benchmarks/refine_gpu_call.sh OUTDIR}
TOTAL_S=${TOTAL_S:-450}
WORK=${WORK:-/tmp/refine_gpu_call}
BATCH_SLICE=${BATCH_SLICE:-8192}
BATCH_BRUTE=${BATCH_BRUTE:-28224}
BATCH_6D=${BATCH_6D:-32768}
SIM=${SIM:---sim mjx --impl warp}
SIM_6D=${SIM_6D:---backend mjx --impl warp}
TINY=${TINY:-}  # --tiny: the small grids of a CPU check
mkdir -p "$OUT" "$WORK"
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=${XLA_PYTHON_CLIENT_PREALLOCATE:-false}
# From a checkout on PYTHONPATH (no install), conf/ and assets/ are not the package's
# `taskpose_mjx.conf` and `taskpose_mjx.assets`, as an install makes them: a package of links
# under WORK does, ahead of the checkout on PYTHONPATH.
if ! (cd / && python -c 'import taskpose_mjx.assets, taskpose_mjx.conf' 2>/dev/null); then
  shim="$WORK/shim/taskpose_mjx"
  rm -rf "$WORK/shim" && mkdir -p "$shim"
  for f in "$PWD"/taskpose_mjx/*; do ln -s "$f" "$shim/"; done
  ln -s "$PWD/assets" "$shim/assets" && ln -s "$PWD/conf" "$shim/conf"
  export PYTHONPATH="$WORK/shim${PYTHONPATH:+:$PYTHONPATH}"
fi
SECONDS=0
left() { echo $((TOTAL_S - SECONDS)); }
stamp() { echo "[refine_gpu_call +${SECONDS}s] $*"; }

{
  stamp "start; budget ${TOTAL_S} s; work ${WORK}"
  { nvidia-smi 2>&1 || true; python -c 'import json; from taskpose_mjx.core.acceptance_map import versions; print(json.dumps(versions()))' 2>&1; env | grep -E '^(PYTHONPATH|XLA_|JAX_|CUDA_VISIBLE)' ; } > "$OUT/env.txt"

  # 1. The adaptive slice: at most 240 s (less when TOTAL_S is under 270 s), the first warp
  # kernel build (about 140 s) included.
  limit=$((TOTAL_S - 30)); ((limit > 240)) && limit=240
  stamp "1. adaptive slice, at most ${limit} s"
  timeout -s INT -k 15 "$limit" python benchmarks/refine_slice.py $SIM $TINY \
    --batch-size "$BATCH_SLICE" --cache "$WORK/slice" --configs k1:2:1 --budget-s $((limit - 20)) \
    --out "$OUT/refine_slice_adaptive.json"
  stamp "1. done (rc $?)"

  # 2. The brute force: until 120 s before the end (330 s of 450), at most 150 s.
  budget=$((TOTAL_S - 120 - SECONDS)); ((budget > 150)) && budget=150; ((budget < 20)) && budget=20
  stamp "2. brute-force slice, budget ${budget} s"
  timeout -s INT -k 15 $((budget + 40)) python benchmarks/refine_slice_brute.py $SIM $TINY \
    --batch-size "$BATCH_BRUTE" --cache "$WORK/slice" --budget-s "$budget"
  stamp "2. done (rc $?)"
  cp "$WORK/slice/fine.json" "$OUT/refine_slice_brute.json" 2>/dev/null

  # 3. The curve, on the CPU (no simulator).
  stamp "3. evaluation"
  cp "$OUT/refine_slice_adaptive.json" "$OUT/refine_slice.json" 2>/dev/null
  JAX_PLATFORMS=cpu timeout -k 5 60 python benchmarks/refine_slice.py --evaluate-only $TINY \
    --cache "$WORK/slice" --configs k1:2:1 --out "$OUT/refine_slice.json"
  stamp "3. done (rc $?)"

  # 4. The 6-D default grid, two levels, in the time left (kept 45 s for the grace and the tar).
  budget=$(($(left) - 45))
  if ((budget >= 30)); then
    stamp "4. 6-D refinement, budget ${budget} s"
    timeout -s INT -k 15 $((budget + 35)) python benchmarks/refine_gpu.py --objects cracker_box \
      $SIM_6D $TINY --batch-size "$BATCH_6D" --budget-s "$budget" --store-dir "$WORK/stores" \
      --out "$OUT/refine_gpu.json"
    stamp "4. done (rc $?)"
  else
    stamp "4. skipped: ${budget} s left"
  fi

  stamp "tar"
  stores=(); for d in slice stores; do [[ -d "$WORK/$d" ]] && stores+=("$d"); done
  tar -czf "$OUT/stores.tar.gz" -C "$WORK" --exclude='slice/chunks' "${stores[@]}" 2>&1
  ls -la "$OUT"
  stamp "end"
} 2>&1 | tee "$OUT/log.txt"
