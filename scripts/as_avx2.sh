#!/usr/bin/env bash
# Run a command as an x86-64 CPU without AVX-512 would run it, on one that has it (docs/demo.md, "On another
# instruction set"): every library here that picks its kernels at run time is held to AVX2. Another CPU rounds
# torch's convolutions otherwise, and that is what moves a trained SML between machines; this reproduces it on one.
#   bash scripts/as_avx2.sh visynth demo --out /tmp/dfx --quiet
# llvmpipe (MuJoCo's software GL) is left alone: it uses 256-bit vectors on both kinds of CPU. Blender's Cycles and
# Embree choose their own kernels and have no such switch.
set -euo pipefail
if [ "$#" -eq 0 ]; then
    echo "usage: bash scripts/as_avx2.sh COMMAND [ARGS...]" >&2
    exit 2
fi
export ATEN_CPU_CAPABILITY=avx2                                  # torch's ATen kernels
export ONEDNN_MAX_CPU_ISA=AVX2 DNNL_MAX_CPU_ISA=AVX2              # oneDNN's convolutions (both spellings)
export MKL_ENABLE_INSTRUCTIONS=AVX2                              # MKL's BLAS
export NPY_DISABLE_CPU_FEATURES="AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"
export OPENCV_CPU_DISABLE=AVX512F,AVX512-SKX,AVX512-COMMON,AVX512-ICL,AVX512-CLX,AVX512-CNL   # OpenCV's names
exec "$@"
