#!/usr/bin/env bash
# The daemon itself (`spinrig run`, the simulated rig at real time) with 64 to 512 channels at
# 51.2 kHz on one core (taskset -c 0): the tacho and N-1 case accelerometers, each recorded,
# decimated for the live view and analysed (speed, orders, waterfall). Prints, per channel
# count: the data recorded, the wall time, the process's CPU share of the core, the loop
# thread's, the blocks and data seconds not analysed (the analysis more than
# daemon.max_analysis_lag_s behind), and the peak RSS. `pace` is data seconds per wall second,
# set-up included: under about 0.97 the machine could not keep real time (the simulated rig's
# signals are made in the same process, on the same core).
#
#   benches/daemon_channels.sh [SECONDS] [CHANNELS...]    (default: 20 s; 64 128 256 512)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-20}
shift || true
counts=("$@")
[ ${#counts[@]} -gt 0 ] || counts=(64 128 256 512)
cargo build --release --quiet
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
printf '%-9s %-7s %-7s %-6s %-9s %-9s %-9s %-10s %-8s\n' channels data_s wall_s pace cpu_core loop_core skipped skipped_s rss_mb
for n in "${counts[@]}"; do
    cfg="$work/c$n.toml"
    cp rig-configs/etc-prototype.toml "$cfg"
    for i in $(seq 2 $((n - 1))); do
        printf '\n[[channels]]\nname = "accel_%d"\nrole = "response"\nunit = "m/s^2"\nrange = 490.0\nnoise_rms = 0.02\n' "$i" >>"$cfg"
    done
    rm -rf "$work/s"
    taskset -c 0 target/release/spinrig run --no-live --quiet --json --duration "$seconds" \
        --config "$cfg" --record-dir "$work/s" >"$work/r.json" 2>"$work/err.txt" || {
        echo "spinrig run with $n channels failed:" >&2
        tail -5 "$work/err.txt" >&2
        exit 1
    }
    python3 - "$work/r.json" "$n" "$seconds" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
n, seconds = int(sys.argv[2]), float(sys.argv[3])
wall = r["wall_time_s"]
print(f'{n:<9} {seconds:<7.0f} {wall:<7.2f} {seconds / wall:<6.2f} {r["cpu_s"] / wall:<9.2f} {r["loop_cpu_s"] / wall:<9.2f} '
      f'{r["skipped_analysis"]:<9} {r["skipped_analysis_s"]:<10.2f} {r["peak_rss_mb"]:<8.1f}')
EOF
    rm -rf "$work/s"
done
