#!/usr/bin/env bash
# Runs every fuzz target (or those named) for SECONDS each and prints, per target, the executions,
# the coverage at the end (libFuzzer's cov / ft) and the crashes found; appends the same to
# fuzz/logs/ledger.tsv and prints the totals over every run recorded there.
#
#   fuzz/run.sh SECONDS [TARGET...]        JOBS=2 runs two targets at a time (default 1)
#
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`). Targets are built without
# a sanitizer (safe Rust; 2-20x the executions) and with overflow checks; one allocation over
# 512 MiB aborts (fuzz/src/lib.rs), `SANITIZER=address` builds with ASan instead. Each corpus starts from
# fuzz/seeds/<target>/ (made by the ignored test `ptr_models::fuzzing::tests::write_fuzz_seeds`) and
# grows in fuzz/corpus/<target>/; a crashing input lands in fuzz/artifacts/<target>/ and becomes a
# regression input under tests/data/fuzz_regressions/<target>/ once fixed.
#
# Limits on every input: 10 s (a hang), 512 MiB in one allocation (a length field taken on trust),
# 2 GB resident.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:?usage: fuzz/run.sh SECONDS [TARGET...]}
shift
all=(tfrecord scenario roundtrip submission record intention_points config_json)
targets=("${@:-${all[@]}}")
jobs=${JOBS:-1}
export SANITIZER=${SANITIZER:-none}
# The tfrecord target writes each input to a scratch file (the file-based readers): keep it in RAM.
if [ -z "${TMPDIR:-}" ] && [ -d /dev/shm ]; then export TMPDIR=/dev/shm; fi
mkdir -p logs corpus artifacts
cargo +nightly fuzz build -O -a -s "$SANITIZER" >logs/build.log 2>&1 || {
  tail -30 logs/build.log
  exit 1
}

run_one() {
  local t=$1
  mkdir -p "corpus/$t" "artifacts/$t"
  cp -n "seeds/$t/"* "corpus/$t/" 2>/dev/null || true
  # Framing is about headers and checksums: small records (the seeds' small-record shards) give
  # many more executions than whole scenarios, which the scenario targets cover.
  local max_len=65536
  [ "$t" = tfrecord ] && max_len=8192
  cargo +nightly fuzz run -O -a -s "$SANITIZER" "$t" "corpus/$t" -- \
    -max_total_time="$secs" -timeout=10 -malloc_limit_mb=512 -rss_limit_mb=2048 \
    -max_len="$max_len" -print_final_stats=1 \
    -artifact_prefix="artifacts/$t/" >"logs/$t.log" 2>&1 || true
}
export -f run_one
export secs
printf '%s\n' "${targets[@]}" | xargs -P "$jobs" -I{} bash -c 'run_one {}'

printf '%-18s %12s %8s %8s %8s %8s\n' target executions exec/s cov ft crashes
for t in "${targets[@]}"; do
  log="logs/$t.log"
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  last=$(grep -E '^#[0-9]+' "$log" | grep 'cov:' | tail -1)
  cov=$(sed -n 's/.*cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.*ft: \([0-9]*\).*/\1/p' <<<"$last")
  crashes=$(find "artifacts/$t" -type f | wc -l)
  printf '%-18s %12s %8s %8s %8s %8s\n' "$t" "${execs:-0}" "${rate:-0}" "${cov:-?}" "${ft:-?}" "$crashes"
  printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$(date -u +%FT%TZ)" "$t" "$secs" "${execs:-0}" "${cov:-}" "${ft:-}" "$crashes" >>logs/ledger.tsv
  if [ "$crashes" -gt 0 ]; then
    find "artifacts/$t" -type f | sed 's/^/    /'
    grep -m1 -A3 -E 'panicked|ERROR: libFuzzer|SUMMARY' "$log" | sed 's/^/    /' || true
  fi
done
echo "totals over logs/ledger.tsv (every run):"
awk -F'\t' '{e[$2]+=$4; s[$2]+=$3} END {for (t in e) printf "  %-18s %12d executions in %d s\n", t, e[t], s[t]}' logs/ledger.tsv | sort
