#!/bin/sh
# Runs every fuzz target one after another (one process each, no parallel jobs: the machine
# is shared) for RUNS executions (default 10^6), or at most MAX_TIME seconds each when that
# is set, from the seeds of seeds.sh, and prints the execution count and time of each.
# Usage: [MAX_TIME=S] fuzz/run_all.sh [RUNS] [TARGET...]
set -eu
cd "$(dirname "$0")"
runs=${1:-1000000}
[ $# -gt 0 ] && shift
targets=${*:-"imu_text gnss_kfgins nav_kfgins rtklib_pos generic_text scenario kfgins_config"}
[ -d corpus ] || ./seeds.sh
mkdir -p logs
for t in $targets; do
    cargo +nightly fuzz run -O "$t" "corpus/$t" -- -runs="$runs" \
        ${MAX_TIME:+-max_total_time=$MAX_TIME} -max_len=8192 -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 > "logs/$t.log" 2>&1 \
        || { echo "$t: FAILED (see fuzz/logs/$t.log)"; tail -40 "logs/$t.log"; exit 1; }
    echo "$t: $(grep -E '^Done [0-9]+ runs' "logs/$t.log" | tail -1) $(grep -E 'stat::number_of_executed_units' "logs/$t.log" | tail -1)"
done
