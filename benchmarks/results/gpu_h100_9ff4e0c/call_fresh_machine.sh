# call 3 of a fresh machine (s2 carried): unpack, then the refinement resumed from the carried store.
cp .wsplit2/s2 /tmp/w/ 2>/dev/null
SECONDS=0
. .gpurun/env.sh
echo "unpacked in ${SECONDS}s"; nvidia-smi -L
RB=$((${CALLB:-580} - SECONDS)) RTAG=_b bash .gpurun/d11.sh
tar czf $OUT/warpcache.tgz -C $HOME/.cache warp 2>/dev/null; ls -la $OUT/warpcache.tgz
