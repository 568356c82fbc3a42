# The default 6-D grid refined two levels (rotations to 3.75 deg, translations to 5 mm), resumed
# from /tmp/w6/stores when there; once complete, 131,072 random finest cells simulated (issue 18).
SECONDS=0
. .gpurun/env.sh
RB=${RB:-560}
mkdir -p /tmp/w6
# A fresh machine: the store as the last call left it.
[ -d /tmp/w6/stores ] || { [ -f .gpurun/stores6d_a.tar.gz ] && tar xzf .gpurun/stores6d_a.tar.gz -C /tmp/w6 && echo "store unpacked"; }
timeout -s INT -k 15 $((RB - 20)) python benchmarks/refine_gpu.py --objects cracker_box --backend mjx --impl warp \
  --batch-size 32768 --budget-s $((RB - 80)) --t-target-mm 5 --check-cells 131072 --store-dir /tmp/w6/stores \
  --out $OUT/refine_gpu6d${RTAG}.json > $OUT/refine6d${RTAG}.log 2>&1
echo "refine rc $? at ${SECONDS}s"; tail -c 1500 $OUT/refine6d${RTAG}.log | tr '\r' '\n' | tail -12
tar czf $OUT/stores6d${RTAG}.tar.gz -C /tmp/w6 stores 2>&1 | tail -2; ls -la $OUT | tail -5
