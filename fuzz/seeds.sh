#!/bin/sh
# Writes the seed corpora of the fuzz targets into fuzz/corpus/<target>/ (not committed):
# the first lines of the recorded drives in the shared data folder (never copied into the
# repository), the scenario files of scenarios/, and a few small hand-made inputs.
# Usage: fuzz/seeds.sh [DATA_DIR]   (default: $NAVFUSE_DATA, else /work/shared/data)
set -eu
here=$(cd "$(dirname "$0")" && pwd)
repo=$(dirname "$here")
data=${1:-${NAVFUSE_DATA:-/work/shared/data}}
k=$data/kingston2008-navinst
r=$data/rtklibexplorer-drive0708
c=$here/corpus
mkdir -p "$c/imu_text" "$c/gnss_kfgins" "$c/nav_kfgins" "$c/rtklib_pos" "$c/generic_text" \
    "$c/scenario" "$c/kfgins_config"

# seed TARGET NAME SELECTOR-BYTE FILE LINES: the selector byte, then the first LINES lines.
seed() {
    [ -f "$4" ] || { echo "missing $4 (skipped)" >&2; return 0; }
    { printf "\\$(printf '%03o' "$3")"; head -n "$5" "$4"; } > "$c/$1/$2"
}
# plain TARGET NAME FILE LINES: the first LINES lines, no selector byte.
plain() {
    [ -f "$3" ] || { echo "missing $3 (skipped)" >&2; return 0; }
    head -n "$4" "$3" > "$c/$1/$2"
}

# IMU: 0 Kingston text (RFU), 1 rtklib drive (accel first, rotation), 2 KF-GINS, 3 CSV.
seed imu_text kingston 0 "$k/imu_10hz.txt" 30
seed imu_text rtklib 1 "$r/imu_gpst_100hz.txt" 30
printf '\002100.000 0.001 -0.002 0.0003 0.01 0.02 -0.049\n100.005 0.001 -0.002 0.0003 0.01 0.02 -0.049\n' \
    > "$c/imu_text/kfgins"
printf '\003t,gx,gy,gz,ax,ay,az\n1.0,0.001,0,0,0.01,0,-0.049\n1.01,0.001,0,0,0.01,0,-0.049\n' > "$c/imu_text/csv"
printf '\357\273\277152143.090 8e-05 -0.0004 -4e-05 0.037 -0.061 9.81\n' > "$c/imu_text/bom"

# KF-GINS GNSS (7 and 13 columns) and .nav: hand-made (the format of the simulator's output).
printf '456300.0 30.4447 114.4718 20.9 0.005 0.004 0.008\n456301.0 30.4448 114.4719 20.9 0.005 0.004 0.008\n' \
    > "$c/gnss_kfgins/seven"
printf '456300.0 30.4447 114.4718 20.9 0.005 0.004 0.008 1.0 0.5 0.0 0.02 0.02 0.03\n' > "$c/gnss_kfgins/thirteen"
printf '2017 456300.000 30.444787 114.471863 20.899 0.0 0.0 0.0 0.854 -2.034 185.702\n2017 456300.005 30.444787 114.471863 20.899 0.001 0.0 0.0 0.854 -2.034 185.703\n' \
    > "$c/nav_kfgins/nav"

# RTKLIB .pos: the original solution of the rtklib drive (header and first epochs); as GNSS
# (selector 0) and as a reference (1).
seed rtklib_pos gnss 0 "$r/original/gnss_1934_sf.pos" 20
seed rtklib_pos reference 1 "$r/original/gnss_1934_sf.pos" 20

# Generic columns: 0 Kingston GNSS, 1 rtklib-drive GNSS, 2 Kingston reference, 3 speed.
seed generic_text kingston_gnss 0 "$k/gnss_bestgps_1hz.txt" 20
seed generic_text rtklib_gnss 1 "$r/gnss_rtk_4hz.txt" 20
seed generic_text kingston_truth 2 "$k/truth_inspva_1hz.txt" 20
seed generic_text kingston_speed 3 "$k/odo_obd2_1hz.txt" 20

# Scenario files and KF-GINS configurations (the repository's, and the importer's output).
for f in "$repo"/scenarios/*/*.yaml; do
    cp "$f" "$c/scenario/$(basename "$(dirname "$f")")-$(basename "$f")"
done
awk '/const EXAMPLE: &str = r#"/ { f = 1; sub(/.*r#"/, ""); print; next } f && /^"#;/ { exit } f { print }' \
    "$repo/crates/scenarios/src/kfgins_config.rs" > "$c/kfgins_config/example.yaml"
grep -v '^imupath' "$c/kfgins_config/example.yaml" > "$c/kfgins_config/no-imupath.yaml"
echo "seeds in $c:"
for t in "$c"/*; do echo "  $(basename "$t"): $(ls "$t" | wc -l) files"; done
