#!/usr/bin/env bash
# Re-run the command of every figure in docs/RESULTS.md, in the order of its sections, one after another.
#
#   tools/reproduce_results.sh [--list] [--only NAME]... [--skip NAME]... [OUT_DIR]
#
# Each step's output goes to OUT_DIR/NAME.out (stderr NAME.err); OUT_DIR/SUMMARY.md gets one row per
# step: the command, its exit status, wall time, CPU time of the step and its children, and the load
# average before it, with the commit measured. Steps run one at a time under `nice -n 10` (the machine
# is shared); the benchmarks with worker processes use their default of two. The minutes in the list
# are rough wall times on the 2-core VM at a load average of ~1; all steps together took 26 minutes idle.
# The timing steps (speed, profile_cascade, latency*) come last: re-run them alone (--only) on a quiet
# machine. Paste the figures into RESULTS.md from the .out files with the commit and load from SUMMARY.md.
#
# The public logs are read where the tests read them: $MAVEKF_SHARED_DATA, else the `shared/data`
# folder beside the checkout. The configurations the "before" rows need are written to OUT_DIR/configs.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$(pwd)
DATA="${MAVEKF_SHARED_DATA:-$(dirname "$REPO")/shared/data}"
PLANE="$DATA/ArduPlane-SITL__master-90700977__banks-wind9.tlog.xz"
if [ -x "$REPO/.venv/bin/mavekf" ]; then BIN="$REPO/.venv/bin"; else BIN="$(dirname "$(command -v mavekf)")"; fi
MK="$BIN/mavekf"
PY="$BIN/python"

LIST=0; ONLY=(); SKIP=(); OUT=""
while [ $# -gt 0 ]; do
    case "$1" in
        --list) LIST=1 ;;
        --only) ONLY+=("$2"); shift ;;
        --skip) SKIP+=("$2"); shift ;;
        -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
        -*) echo "reproduce_results.sh: unknown option $1" >&2; exit 2 ;;
        *) OUT="$1" ;;
    esac
    shift
done
OUT="${OUT:-$REPO/results-$(git rev-parse --short HEAD)}"
CFG="$OUT/configs"

# NAME | minutes | RESULTS.md section (the figure) | command (a bash word list; $MK, $PLANE, $DATA, $CFG expand)
STEPS=$(cat <<'EOF'
arduplane_cascade|1|ArduPlane SITL flight: cascade, EKF3 and DCM rows|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250
arduplane_ins|1|ArduPlane SITL flight: INS row|$MK bench reallog $PLANE --estimator ins --truth-wind 9@250
arduplane_ins_from_start|1|ArduPlane SITL flight from its first sample: INS|$MK bench reallog $PLANE --estimator ins --truth-wind 9@250 --skip 0
arduplane_cascade_from_start|1|ArduPlane SITL flight from its first sample: cascade, EKF3, DCM|$MK bench reallog $PLANE --estimator cascade --truth-wind 9@250 --skip 0
arduplane_half_rho|1|Airspeed calibration: "read as 1/2 rho V^2" row|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/old.toml
arduplane_no_slope|1|ArduPlane SITL flight: the cascade without the bias's temperature slope|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/noslope.toml
arduplane_cascade_at_arrival|1|ArduPlane SITL flight: the cascade with IMU and magnetometer at their messages' times|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/arrival.toml
arduplane_ins_at_arrival|1|ArduPlane SITL flight: the INS with IMU and magnetometer at their messages' times|$MK bench reallog $PLANE --estimator ins --truth-wind 9@250 --config $CFG/arrival.toml
arduplane_ins_d10|1|Full-state filter: "gps_delay_s = 0.10" row|$MK bench reallog $PLANE --estimator ins --truth-wind 9@250 --config $CFG/d10.toml
thin_25|1|The default at lower IMU rates: the flight's IMU thinned to 25 Hz|$PY tools/thin_imu_stream.py $PLANE $CFG/plane_imu25.tlog 2
lowrate_25_ins|1|The default at lower IMU rates: 25 Hz, INS|$MK bench reallog $CFG/plane_imu25.tlog --estimator ins --truth-wind 9@250
lowrate_25_cascade|1|The default at lower IMU rates: 25 Hz, cascade|$MK bench reallog $CFG/plane_imu25.tlog --estimator cascade --truth-wind 9@250
thin_17|1|The default at lower IMU rates: the flight's IMU thinned to 16.7 Hz|$PY tools/thin_imu_stream.py $PLANE $CFG/plane_imu17.tlog 3
lowrate_17_ins|1|The default at lower IMU rates: 16.7 Hz, INS|$MK bench reallog $CFG/plane_imu17.tlog --estimator ins --truth-wind 9@250
lowrate_17_cascade|1|The default at lower IMU rates: 16.7 Hz, cascade|$MK bench reallog $CFG/plane_imu17.tlog --estimator cascade --truth-wind 9@250
thin_10|1|The default at lower IMU rates: the flight's IMU thinned to 10 Hz|$PY tools/thin_imu_stream.py $PLANE $CFG/plane_imu10.tlog 5
lowrate_10_ins|1|The default at lower IMU rates: 10 Hz, INS|$MK bench reallog $CFG/plane_imu10.tlog --estimator ins --truth-wind 9@250
lowrate_10_cascade|1|The default at lower IMU rates: 10 Hz, cascade|$MK bench reallog $CFG/plane_imu10.tlog --estimator cascade --truth-wind 9@250
thin_4|1|The default at lower IMU rates: the flight's IMU thinned to 4.2 Hz|$PY tools/thin_imu_stream.py $PLANE $CFG/plane_imu4.tlog 12
lowrate_4_ins|1|The default at lower IMU rates: 4.2 Hz, INS|$MK bench reallog $CFG/plane_imu4.tlog --estimator ins --truth-wind 9@250
lowrate_4_cascade|1|The default at lower IMU rates: 4.2 Hz, cascade|$MK bench reallog $CFG/plane_imu4.tlog --estimator cascade --truth-wind 9@250
thin_2|1|The default at lower IMU rates: the flight's IMU thinned to 2.5 Hz|$PY tools/thin_imu_stream.py $PLANE $CFG/plane_imu2.tlog 20
lowrate_2_ins|1|The default at lower IMU rates: 2.5 Hz, INS|$MK bench reallog $CFG/plane_imu2.tlog --estimator ins --truth-wind 9@250
lowrate_2_cascade|1|The default at lower IMU rates: 2.5 Hz, cascade|$MK bench reallog $CFG/plane_imu2.tlog --estimator cascade --truth-wind 9@250
sim_2hz|1|The default at lower IMU rates: the simulated mission at Mission Planner's 2 Hz (the tlog)|$BIN/mavekf-sitl --tlog $CFG/sim2hz.tlog --duration 600 --seed 3 --imu-rate 2 -q
lowrate_sim2_ins|1|The default at lower IMU rates: the simulated mission at 2 Hz, INS|$MK bench reallog $CFG/sim2hz.tlog --estimator ins
lowrate_sim2_cascade|1|The default at lower IMU rates: the simulated mission at 2 Hz, cascade|$MK bench reallog $CFG/sim2hz.tlog --estimator cascade
sensor_timing|1|The IMU's, the magnetometer's and the GPS's timing on the ArduPlane flight|$PY tools/sensor_timing.py $PLANE
alter_noasp|1|The ArduPlane flight altered: no airspeed sensor (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_noasp.tlog no-airspeed
altered_noasp_ins|1|The ArduPlane flight altered: no airspeed sensor, INS|$MK bench reallog $CFG/plane_noasp.tlog --estimator ins --truth-wind 9@250
altered_noasp_cascade|1|The ArduPlane flight altered: no airspeed sensor, cascade|$MK bench reallog $CFG/plane_noasp.tlog --estimator cascade --truth-wind 9@250
alter_nomag|1|The ArduPlane flight altered: no compass (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_nomag.tlog no-mag
altered_nomag_ins|1|The ArduPlane flight altered: no compass, INS|$MK bench reallog $CFG/plane_nomag.tlog --estimator ins --truth-wind 9@250
altered_nomag_cascade|1|The ArduPlane flight altered: no compass, cascade|$MK bench reallog $CFG/plane_nomag.tlog --estimator cascade --truth-wind 9@250
alter_hardiron36|1|The ArduPlane flight altered: a 36 mgauss hard iron (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_hardiron36.tlog mag-offset=30,-20,25
altered_hardiron36_ins|1|The ArduPlane flight altered: a 36 mgauss hard iron, INS|$MK bench reallog $CFG/plane_hardiron36.tlog --estimator ins --truth-wind 9@250
altered_hardiron36_cascade|1|The ArduPlane flight altered: a 36 mgauss hard iron, cascade|$MK bench reallog $CFG/plane_hardiron36.tlog --estimator cascade --truth-wind 9@250
alter_hardiron150|1|The ArduPlane flight altered: a 150 mgauss hard iron (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_hardiron150.tlog mag-offset=120,-80,60
altered_hardiron150_ins|1|The ArduPlane flight altered: a 150 mgauss hard iron, INS|$MK bench reallog $CFG/plane_hardiron150.tlog --estimator ins --truth-wind 9@250
altered_hardiron150_cascade|1|The ArduPlane flight altered: a 150 mgauss hard iron, cascade|$MK bench reallog $CFG/plane_hardiron150.tlog --estimator cascade --truth-wind 9@250
alter_pitot085|1|The ArduPlane flight altered: a pitot reading 15 % of dp low (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_pitot085.tlog pitot-scale=0.85
altered_pitot085_ins|1|The ArduPlane flight altered: a pitot reading 15 % of dp low, INS|$MK bench reallog $CFG/plane_pitot085.tlog --estimator ins --truth-wind 9@250
altered_pitot085_cascade|1|The ArduPlane flight altered: a pitot reading 15 % of dp low, cascade|$MK bench reallog $CFG/plane_pitot085.tlog --estimator cascade --truth-wind 9@250
alter_imubias|1|The ArduPlane flight altered: gyro and accelerometer biases (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_imubias.tlog gyro-bias=9,-6,5 accel-bias=20,-15,10
altered_imubias_ins|1|The ArduPlane flight altered: gyro and accelerometer biases, INS|$MK bench reallog $CFG/plane_imubias.tlog --estimator ins --truth-wind 9@250
altered_imubias_cascade|1|The ArduPlane flight altered: gyro and accelerometer biases, cascade|$MK bench reallog $CFG/plane_imubias.tlog --estimator cascade --truth-wind 9@250
alter_imunoise|1|The ArduPlane flight altered: IMU noise (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_imunoise.tlog imu-noise=10,30
altered_imunoise_ins|1|The ArduPlane flight altered: IMU noise, INS|$MK bench reallog $CFG/plane_imunoise.tlog --estimator ins --truth-wind 9@250
altered_imunoise_cascade|1|The ArduPlane flight altered: IMU noise, cascade|$MK bench reallog $CFG/plane_imunoise.tlog --estimator cascade --truth-wind 9@250
alter_drop10|1|The ArduPlane flight altered: 10 % of the messages lost (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_drop10.tlog drop=0.1
altered_drop10_ins|1|The ArduPlane flight altered: 10 % of the messages lost, INS|$MK bench reallog $CFG/plane_drop10.tlog --estimator ins --truth-wind 9@250
altered_drop10_cascade|1|The ArduPlane flight altered: 10 % of the messages lost, cascade|$MK bench reallog $CFG/plane_drop10.tlog --estimator cascade --truth-wind 9@250
alter_drop30|1|The ArduPlane flight altered: 30 % of the messages lost (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_drop30.tlog drop=0.3
altered_drop30_ins|1|The ArduPlane flight altered: 30 % of the messages lost, INS|$MK bench reallog $CFG/plane_drop30.tlog --estimator ins --truth-wind 9@250
altered_drop30_cascade|1|The ArduPlane flight altered: 30 % of the messages lost, cascade|$MK bench reallog $CFG/plane_drop30.tlog --estimator cascade --truth-wind 9@250
alter_start400|1|The ArduPlane flight altered: the log starting in flight at 400 s (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_start400.tlog start=400
altered_start400_ins|1|The ArduPlane flight altered: the log starting in flight at 400 s, INS|$MK bench reallog $CFG/plane_start400.tlog --estimator ins --truth-wind 9@250
altered_start400_cascade|1|The ArduPlane flight altered: the log starting in flight at 400 s, cascade|$MK bench reallog $CFG/plane_start400.tlog --estimator cascade --truth-wind 9@250
alter_antenna|1|The ArduPlane flight altered: the GPS antenna 0.55 m from the IMU (the tlog)|$PY tools/alter_tlog.py $PLANE $CFG/plane_antenna.tlog gps-antenna=0.2,0.5,-0.1
altered_antenna_ins|1|The ArduPlane flight altered: the GPS antenna 0.55 m from the IMU, INS|$MK bench reallog $CFG/plane_antenna.tlog --estimator ins --truth-wind 9@250
altered_antenna_cascade|1|The ArduPlane flight altered: the GPS antenna 0.55 m from the IMU, cascade|$MK bench reallog $CFG/plane_antenna.tlog --estimator cascade --truth-wind 9@250
altered_antenna_ins_ignored|1|The ArduPlane flight altered: the GPS antenna 0.55 m from the IMU ignored, INS|$MK bench reallog $CFG/plane_antenna.tlog --estimator ins --truth-wind 9@250 --config $CFG/antenna_at_imu.toml
altered_antenna_cascade_ignored|1|The ArduPlane flight altered: the GPS antenna 0.55 m from the IMU ignored, cascade|$MK bench reallog $CFG/plane_antenna.tlog --estimator cascade --truth-wind 9@250 --config $CFG/antenna_at_imu.toml
starts_in_flight|5|The ArduPlane flight altered: starts in flight at 12 times|$PY tools/starts_in_flight.py $PLANE --truth-wind 9@250
altered_hardiron36_cascade_hi|1|The ArduPlane flight altered: the cascade with its hard-iron learner|$MK bench reallog $CFG/plane_hardiron36.tlog --estimator cascade --truth-wind 9@250 --config $CFG/hard_iron.toml
altered_hardiron150_cascade_hi|1|The ArduPlane flight altered: the cascade with its hard-iron learner|$MK bench reallog $CFG/plane_hardiron150.tlog --estimator cascade --truth-wind 9@250 --config $CFG/hard_iron.toml
arduplane_cascade_hi|1|The ArduPlane flight altered: the cascade with its hard-iron learner, the flight as it is|$MK bench reallog $PLANE --estimator cascade --truth-wind 9@250 --config $CFG/hard_iron.toml
stage1_none|1|Stage 1, each change alone: "none" row|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/today.toml
stage1_residual|1|Stage 1, each change alone: "GPS residual acceleration" row|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/residual.toml
stage1_pause|1|Stage 1, each change alone: "+ bias pause" row|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/pause.toml
stage1_bias30|1|Stage 1, each change alone: "faster bias integral" row|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/bias30.toml
stage1_turn|1|Stage 1, each change alone: "noise growing with omega x v" row|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/turn.toml
stage1_residual_turn|1|Stage 1, each change alone: "residual + turn_model_error" row|$MK bench reallog --estimator cascade $PLANE --truth-wind 9@250 --config $CFG/residual_turn.toml
nonwing_20211202|1|Logs that are not fixed-wing fliers|$MK bench reallog --estimator cascade $DATA/brunoolivieri__mavlink-logs__20211202-132614.tlog --skip 0
nonwing_20211208|1|Logs that are not fixed-wing fliers|$MK bench reallog --estimator cascade $DATA/brunoolivieri__mavlink-logs__20211208-151717.tlog --skip 0
nonwing_codelever|1|Logs that are not fixed-wing fliers|$MK bench reallog --estimator cascade $DATA/code-lever__mavlink-log__2013-10-13_16-58-51.tlog --skip 0
nonwing_vtol|1|Logs that are not fixed-wing fliers (vtol)|$MK bench reallog --estimator cascade $DATA/ArduPilot__UAVLogViewer__vtol.tlog --skip 0
public_logs|2|Replaying the public logs: cascade|$MK replay --estimator cascade $DATA/*.tlog $DATA/*.bin $DATA/*.ulg --jobs 2 --json
public_logs_ins|2|Replaying the public logs: --estimator ins|$MK replay $DATA/*.tlog $DATA/*.bin $DATA/*.ulg --jobs 2 --json --estimator ins
accuracy|5|Simulated mission: the four phase tables (5 seeds)|$MK bench accuracy --estimator cascade --seeds 5 --markdown
accuracy_seeds12|2|Simulated mission, seeds 1-2: the baseline of the 2-seed rows|$MK bench accuracy --estimator cascade --seeds 2 --markdown
accuracy_still_air|2|Simulated mission, what limits it: "no turbulence" row|$MK bench accuracy --estimator cascade --seeds 2 --sitl-args=--turbulence=none --markdown
accuracy_ideal_sensors|2|Simulated mission, what limits it: "ideal sensors" row|$MK bench accuracy --estimator cascade --seeds 2 --sitl-args=--ideal-sensors --markdown
mission_stage1_none|2|Stage 1, each change alone: the mission with none of them|$MK bench accuracy --estimator cascade --seeds 2 --markdown --config $CFG/today.toml
faults|4|Faults: the cascade (11 scenarios x 3 seeds)|$MK bench faults --estimator cascade --markdown
faults_ins|4|Faults: the full-state filter (11 scenarios x 3 seeds)|$MK bench faults --estimator ins --markdown
speed|5|Cost and replay throughput, each estimator; --jobs 2|$MK bench speed --estimator cascade --kinds cascade,ins,vgo --markdown
profile_cascade|2|Cost: where the cascade's time goes|$PY tools/profile_cascade.py
latency|1|Latency and the daemon's CPU: with the simulator's truth|$MK bench latency --estimator cascade
latency_no_truth|1|Latency and the daemon's CPU: without truth messages|$MK bench latency --estimator cascade --no-truth
latency_ins|1|Latency and the daemon's CPU: the default estimator (ins), with truth|$MK bench latency --estimator ins
latency_ins_no_truth|1|Latency and the daemon's CPU: the default estimator (ins), without truth|$MK bench latency --estimator ins --no-truth
EOF
)

wanted() {
    local n=$1 x
    for x in "${SKIP[@]+"${SKIP[@]}"}"; do [ "$x" = "$n" ] && return 1; done
    [ ${#ONLY[@]} -eq 0 ] && return 0
    for x in "${ONLY[@]}"; do [ "$x" = "$n" ] && return 0; done
    return 1
}

if [ "$LIST" = 1 ]; then
    total=0
    while IFS='|' read -r name min what cmd; do
        wanted "$name" || continue
        printf '%-24s ~%3s min  %s\n%26s%s\n' "$name" "$min" "$what" "" "$cmd"
        total=$((total + min))
    done <<< "$STEPS"
    echo "total ~$total min"
    exit 0
fi

[ -d "$DATA" ] || { echo "reproduce_results.sh: public logs not found at $DATA (set MAVEKF_SHARED_DATA)" >&2; exit 2; }
mkdir -p "$CFG"
# "before" settings of docs/RESULTS.md: airspeed read as 1/2 rho V^2 (2/rho0), this log's measured GPS delay,
# and stage 1 without the issue-10 changes (today.toml), then each change alone
printf '[input]\nairspeed_ratio = 1.632653\n' > "$CFG/old.toml"
printf '[input]\ngps_delay_s = 0.10\n' > "$CFG/d10.toml"
printf '[estimator.attitude]\ngyro_bias_tempco_span_c = 0.0\n' > "$CFG/noslope.toml"
printf '[input]\nmag_delay_s = 0.0\nimu_filter_delay_s = 0.0\n' > "$CFG/arrival.toml"
printf '[estimator.heading]\nhard_iron_initial_sd_gauss = 0.02\n' > "$CFG/hard_iron.toml"
printf '[input]\ngps_antenna_m = [0.0, 0.0, 0.0]\n' > "$CFG/antenna_at_imu.toml"
today() { printf '[estimator.attitude]\nmanoeuvre_compensation = %s\ngyro_bias_time_constant_s = %s\nbias_max_manoeuvre_ratio = %s\nturn_model_error = %s\n' "$@"; }
today false 100 1e9 0.0 > "$CFG/today.toml"
today true 100 1e9 0.0 > "$CFG/residual.toml"
today true 100 3.0 0.0 > "$CFG/pause.toml"
today false 30 1e9 0.0 > "$CFG/bias30.toml"
today false 100 1e9 0.05 > "$CFG/turn.toml"
today true 100 1e9 0.05 > "$CFG/residual_turn.toml"

commit=$(git rev-parse --short HEAD)
dirty=$(git status --porcelain --untracked-files=no | head -c1)
{
    echo "# docs/RESULTS.md re-run at $commit${dirty:+ (with uncommitted changes)}, $(date -u '+%Y-%m-%d %H:%M UTC')"
    echo
    echo "| step | figure | command | exit | wall s | CPU s | load before |"
    echo "|---|---|---|---|---|---|---|"
} > "$OUT/SUMMARY.md"
export MAVEKF_SHARED_DATA="$DATA"
while IFS='|' read -r name min what cmd; do
    wanted "$name" || continue
    words=$(eval "echo $cmd")
    load=$(cut -d' ' -f1-3 /proc/loadavg)
    echo "== $name (~$min min): $words"
    t0=$(date +%s)
    rc=0
    # CPU time of the step and its children (worker processes, the simulator): bash's `times` after it
    ( eval "nice -n 10 $cmd" > "$OUT/$name.out" 2> "$OUT/$name.err"; times > "$OUT/$name.times" ) || rc=$?
    wall=$(( $(date +%s) - t0 ))
    cpu=$("$PY" - "$OUT/$name.times" <<'PYEOF'
import re, sys
try:
    lines = open(sys.argv[1]).read().split("\n")
    child = lines[1].split()  # children's user and system time, e.g. 1m2.500s
    parts = [re.match(r"(\d+)m([\d.]+)s", x).groups() for x in child]
    print("%.0f" % sum(int(m) * 60 + float(s) for m, s in parts))
except Exception:
    print("-")
PYEOF
)
    # the command as RESULTS.md writes it: no paths of this machine
    shown=${cmd//\$MK/mavekf}; shown=${shown//\$PY/python}
    echo "| $name | $what | \`${shown//|/\\|}\` | $rc | $wall | $cpu | $load |" >> "$OUT/SUMMARY.md"
    echo "   exit $rc, ${wall} s wall, ${cpu} s CPU (load before: $load)"
done <<< "$STEPS"
echo "summary: $OUT/SUMMARY.md"
