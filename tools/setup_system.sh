#!/usr/bin/env bash
# System libraries pom-study needs beyond PyPI: a libLLVM that drjit's LLVM backend supports
# (Debian 12's default libLLVM 15 aborts inside drjit). Idempotent; never fatal, because
# pom-study falls back to Mitsuba's scalar variant without it.
set -u
have_llvm() { ls /usr/lib/x86_64-linux-gnu/libLLVM-1[6-9]*.so* /usr/lib/x86_64-linux-gnu/libLLVM-2*.so* >/dev/null 2>&1; }
if have_llvm; then exit 0; fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "pom-study setup: installing Debian's libllvm19 for Mitsuba's llvm_ad_rgb variant"
  apt-get update -qq >/dev/null 2>&1 || true
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null 2>&1 \
    || echo "pom-study setup: apt-get install libllvm19 failed; Mitsuba will use scalar_rgb"
else
  echo "pom-study setup: no supported libLLVM; run 'sudo apt-get install -y libllvm19' for the fast llvm_ad_rgb variant"
fi
exit 0
