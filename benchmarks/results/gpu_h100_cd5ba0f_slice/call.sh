# call 4 of a fresh machine (s0-s2 in /tmp/w): the slice's brute force and adaptive maps K = 1, 2, 4.
SECONDS=0
. .gpurun/env.sh
mkdir -p $HOME/.cache && tar xzf .gpurun/warpcache.tgz -C $HOME/.cache && echo "warp cache in place"
echo "ready in ${SECONDS}s"; nvidia-smi -L
bash benchmarks/refine_slice_call.sh $OUT/slice > $OUT/slice_call.log 2>&1
echo "call rc $? at ${SECONDS}s"; tr '\r' '\n' < $OUT/slice_call.log | grep "refine_slice_call\|wrong)\|^| " | tail -40
