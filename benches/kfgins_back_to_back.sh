#!/usr/bin/env bash
# Back-to-back CPU time of KF-GINS (the C++ reference) and navfuse on the same KF-GINS
# configuration and files, alternating the two programs so that both see the same machine load.
#
# usage: benches/kfgins_back_to_back.sh KF-GINS-BINARY [ROUNDS]
#   env: NAVFUSE  navfuse binary                 (default target/release/navfuse)
#        DATA     folder with kf-gins.yaml        (default target/full-job/60min, written by
#                                                  `cargo bench --bench full_job`)
#        EPOCHS   IMU epochs of that drive        (default: lines of the IMU file − 1: the first
#                                                  epoch initialises and is not written)
# Each program runs from DATA (the configuration's paths are relative to it); KF-GINS writes
# into the configuration's outputpath, navfuse into $DATA/navfuse-bench. Prints every run and,
# per program, the minimum user+sys CPU time, µs per epoch, the peak RSS of that run, and the
# ratio. How to build KF-GINS: BENCHMARKS.md §3.
set -euo pipefail

KFGINS=${1:?usage: kfgins_back_to_back.sh KF-GINS-BINARY [ROUNDS]}
ROUNDS=${2:-3}
NAVFUSE=$(realpath "${NAVFUSE:-target/release/navfuse}")
KFGINS=$(realpath "$KFGINS")
DATA=${DATA:-target/full-job/60min}
[ -x "$KFGINS" ] || { echo "not an executable: $KFGINS" >&2; exit 1; }
[ -x "$NAVFUSE" ] || { echo "not an executable: $NAVFUSE (cargo build --release)" >&2; exit 1; }
[ -f "$DATA/kf-gins.yaml" ] || { echo "no $DATA/kf-gins.yaml (cargo bench --bench full_job)" >&2; exit 1; }
imu=$(awk -F': *' '$1=="imupath"{print $2}' "$DATA/kf-gins.yaml")
EPOCHS=${EPOCHS:-$(( $(wc -l <"$DATA/$imu") - 1 ))}
out=$(awk -F': *' '$1=="outputpath"{print $2}' "$DATA/kf-gins.yaml")
mkdir -p "$DATA/${out:-kf-gins-output}" "$DATA/navfuse-bench"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
run() { # NAME COMMAND...: one timed run, appended to $tmp/results
    local name=$1
    shift
    (cd "$DATA" && /usr/bin/time -f "%U %S %M" -o "$tmp/t" "$@" >"$tmp/log" 2>&1) ||
        { echo "$name failed:" >&2; tail -5 "$tmp/log" >&2; exit 1; }
    read -r u s m <"$tmp/t"
    printf '%-8s round %d  user %6.2f s  sys %5.2f s  peak RSS %7d kB\n' "$name" "$round" "$u" "$s" "$m"
    echo "$name $u $s $m" >>"$tmp/results"
}
echo "$DATA: $EPOCHS epochs, $ROUNDS rounds, load average $(cut -d' ' -f1-3 /proc/loadavg)"
for round in $(seq 1 "$ROUNDS"); do
    run KF-GINS "$KFGINS" kf-gins.yaml
    run navfuse "$NAVFUSE" run kf-gins.yaml --out navfuse-bench
done
awk -v ep="$EPOCHS" '
    { t = $2 + $3; if (!($1 in best) || t < best[$1]) { best[$1] = t; rss[$1] = $4 } }
    END {
        for (p in best)
            printf "%-8s min user+sys %7.3f s  %6.3f us/epoch  peak RSS %.1f MB\n",
                p, best[p], best[p] / ep * 1e6, rss[p] / 1024
        if (("KF-GINS" in best) && ("navfuse" in best))
            printf "KF-GINS / navfuse CPU time: %.2f\n", best["KF-GINS"] / best["navfuse"]
    }' "$tmp/results"
