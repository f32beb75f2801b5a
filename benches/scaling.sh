#!/usr/bin/env bash
# Parallel scaling of `flexmc run` against this machine's own ceiling.
# For each study, in one go on an otherwise idle machine:
#   t1       one single-thread run of N samples;
#   ceiling  T single-thread runs of N samples started together (independent
#            processes: what the machine's cores, caches and memory allow);
#   flexmc   one T-thread run of the same N samples.
# Every run computes the same samples (samples differ in cost, so other ids would
# not be the same work). It prints the ceiling speed-up T·t1/t_ceiling, flexmc's
# t1/t_flexmc, and their ratio t_ceiling/(T·t_flexmc) (1.0 = flexmc reaches the
# machine's ceiling).
# Usage: benches/scaling.sh [T]   (default T = the core count; SPECS="study.toml:N …")
set -euo pipefail
cd "$(dirname "$0")/.."
T=${1:-$(nproc)}
cargo build --release --locked -q
bin=target/release/flexmc
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
now() { date +%s.%N; }
run() { "$bin" run "$1" --samples "$2" --threads "$3" --out "$4" > /dev/null; }
printf '%-34s %6s %3s %9s %10s %10s %8s %8s %6s\n' study N T t1_s ceiling_s flexmc_s ceiling flexmc ratio
# study:N pairs (N sized for ~10-25 s single-threaded here); override with SPECS.
specs=${SPECS:-"dispersions/greensite-maxq.toml:8000 dispersions/fin-missile.toml:400 dispersions/heavy-lift.toml:200"}
for spec in $specs; do
  study=${spec%%:*}; n=${spec##*:}
  run "$study" 8 1 "$tmp/warm"; rm -rf "$tmp"/*
  a=$(now); run "$study" "$n" 1 "$tmp/one"; b=$(now)
  t1=$(echo "$b - $a" | bc -l)
  a=$(now)
  for k in $(seq 1 "$T"); do run "$study" "$n" 1 "$tmp/ceil$k" & done
  wait
  b=$(now)
  tc=$(echo "$b - $a" | bc -l)
  a=$(now); run "$study" "$n" "$T" "$tmp/flexmc"; b=$(now)
  tf=$(echo "$b - $a" | bc -l)
  printf '%-34s %6d %3d %9.2f %10.2f %10.2f %8.3f %8.3f %6.3f\n' "$study" "$n" "$T" "$t1" "$tc" "$tf" \
    "$(echo "$T * $t1 / $tc" | bc -l)" "$(echo "$t1 / $tf" | bc -l)" "$(echo "$tc / ($T * $tf)" | bc -l)"
  rm -rf "$tmp"/*
done
