# call 4 of a fresh machine (s0-s2 in /tmp/w): level 0 of the default 6-D grid with K sub-cell draws
# (K = 2, then 4 in the time left), stopped at the budget once level 1's blocks are chosen (issue 18).
SECONDS=0
. .gpurun/env.sh
mkdir -p $HOME/.cache && tar xzf .gpurun/warpcache.tgz -C $HOME/.cache && echo "warp cache in place"
echo "ready in ${SECONDS}s"; nvidia-smi -L
for K in 2 4; do
  if [ $K = 2 ]; then B=175; else B=$((585 - SECONDS - 30)); [ $B -gt 380 ] && B=380; fi
  [ $B -lt 150 ] && { echo "no time left for K=$K"; break; }
  echo "K=$K budget ${B}s at ${SECONDS}s"
  timeout -s INT -k 15 $((B + 28)) python benchmarks/refine_gpu.py --objects cracker_box --backend mjx --impl warp \
    --batch-size 32768 --budget-s $B --t-target-mm 5 --samples-per-cell $K --store-dir /tmp/wk$K \
    --out $OUT/refine_gpu6d_k$K.json > $OUT/refine6d_k$K.log 2>&1
  echo "K=$K rc $? at ${SECONDS}s"; tail -c 800 $OUT/refine6d_k$K.log | tr '\r' '\n' | tail -4
  tar czf $OUT/stores6d_k$K.tar.gz -C /tmp/wk$K . 2>&1 | tail -1
done
ls -la $OUT
