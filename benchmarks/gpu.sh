#!/usr/bin/env bash
# The GPU run of bench_scale.py, prepared for a machine with an NVIDIA GPU and a CUDA jaxlib
# (for example `pip install -e ".[bench]" "jax[cuda12]"` where the machine can reach an index).
# One command, under about 8 minutes: the quick sweep's GPU sections (no simulated CPU
# devices, no process-per-run memory runs), its JSON and log written to $OUT (or ./out).
# Usage: bash benchmarks/gpu.sh
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-benchmarks/out}"
mkdir -p "$out"
python - <<'PY'
import jax
print("devices:", jax.devices())
assert jax.default_backend() == "gpu", "no GPU backend: install a CUDA jaxlib"
PY
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm --format=csv | tee "$out/gpu.txt"
timeout 480 python benchmarks/bench_scale.py --quick --sections n,window,iters,batch,grad,roofline \
  --out "$out/scale_gpu.json" 2>&1 | tee "$out/scale_gpu.log"
