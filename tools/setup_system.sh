#!/usr/bin/env bash
# System packages pom-study needs beyond PyPI: a libLLVM that drjit's LLVM backend supports
# (Debian 12's default libLLVM 15 aborts inside drjit), and Debian's chromium, the headless
# browser that checks the report and the grader's pages as a reader sees them and prints
# the report as PDF (--pdf). Idempotent; never fatal: pom-study falls back to Mitsuba's
# scalar variant without the first, and only the browser tests and --pdf need the second.
set -u
# (ls of both patterns failed whenever one matched nothing: libLLVM 19 alone was installed
# again on every setup)
have_llvm() {
  for f in /usr/lib/x86_64-linux-gnu/libLLVM-1[6-9]*.so* /usr/lib/x86_64-linux-gnu/libLLVM-2*.so*; do
    [ -e "$f" ] && return 0
  done
  return 1
}
have_browser() { command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; }
missing=""
have_llvm || missing="$missing libllvm19"
have_browser || missing="$missing chromium"
if [ -z "$missing" ]; then exit 0; fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "pom-study setup: installing Debian's$missing"
  apt-get update -qq >/dev/null 2>&1 || true
  for pkg in $missing; do
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$pkg" >/dev/null 2>&1 \
      || echo "pom-study setup: apt-get install $pkg failed"
  done
else
  echo "pom-study setup: missing$missing; run 'sudo apt-get install -y$missing' (libllvm19: Mitsuba's fast llvm_ad_rgb variant; chromium: the browser tests and --pdf)"
fi
exit 0
