#!/usr/bin/env bash
# Copyright 2026 halfcar maintainers. Licensed under the Apache License, Version 2.0.
#
# Run the halfcar graph with ros2 run and record it with ros2 bag record -s mcap (SPEC section 5):
#
#   run_graph.sh --controller C --road R [--duration S] [--params YAML] [--out DIR]
#                [--namespace NS] [--standby C2 ...] [--diagnostics]
#
# Starts road_node, the controller node C, a standby (lifecycle state inactive) node of
# every --standby controller, and plant_node (each with --ros-args -r __ns:=NS, default
# /halfcar, --params-file), and ros2 bag record of the seven SPEC topics (and /diagnostics
# with --diagnostics).  The plant waits until the recorder is subscribed, runs the
# duration (default: the road preset's) and exits; then the controllers and the road are
# stopped and, last, the recorder, so the bag holds every step.  A controller may leave
# (a swap: ros2 run halfcar_bringup halfcar_swap --to C2, or kill it and start another):
# the graph ends when the plant does.  Ctrl-C stops the plant first, at a step boundary,
# and then the rest in the same order.
# Every process gets SIGINT in its own process group (set -m; SPEC section 9).
# Needs a sourced ROS 2 Jazzy and workspace (source install/setup.bash).
set -euo pipefail
set -m

QUEUE_DEPTH=2000   # halfcar_plant.qos.QUEUE_DEPTH (tests check it)
# The seven recorded topics: halfcar_bringup.composed.RECORDED_TOPICS (tests check it).
TOPICS=(road/profile body/accel body/corners suspension/deflection tyre/load state actuator/force)
# Can this python3 run the nodes? The launch file asks the same (halfcar.launch.py, _node_python).
NODE_PYTHON_PROBE='import importlib.util, sys, rclpy; sys.exit(importlib.util.find_spec("numba") is None)'

usage() {
    echo "usage: run_graph.sh --controller {passive,pid,ipid,mfaflc,skyhook,groundhook,hybrid,lqr,lqg,hinf,mpc,policy} --road {bump,sine,random}" \
         "[--duration S] [--params YAML] [--out DIR] [--namespace NS] [--standby C ...]" \
         "[--diagnostics]"
}

die() {
    echo "run_graph.sh: $*" >&2
    exit 2
}

controller=''
road=''
duration=''
params=''
out='bags'
namespace=/halfcar
standby=()
diagnostics=0
while [ $# -gt 0 ]; do
    case "$1" in
        --controller) [ $# -ge 2 ] || die "--controller needs a value"; controller=$2; shift 2 ;;
        --road) [ $# -ge 2 ] || die "--road needs a value"; road=$2; shift 2 ;;
        --duration) [ $# -ge 2 ] || die "--duration needs a value"; duration=$2; shift 2 ;;
        --params) [ $# -ge 2 ] || die "--params needs a value"; params=$2; shift 2 ;;
        --out) [ $# -ge 2 ] || die "--out needs a value"; out=$2; shift 2 ;;
        --namespace) [ $# -ge 2 ] || die "--namespace needs a value"; namespace=$2; shift 2 ;;
        --standby) [ $# -ge 2 ] || die "--standby needs a value"; standby+=("$2"); shift 2 ;;
        --diagnostics) diagnostics=1; shift ;;
        --controller=*) controller=${1#*=}; shift ;;
        --road=*) road=${1#*=}; shift ;;
        --duration=*) duration=${1#*=}; shift ;;
        --params=*) params=${1#*=}; shift ;;
        --out=*) out=${1#*=}; shift ;;
        --namespace=*) namespace=${1#*=}; shift ;;
        --standby=*) standby+=("${1#*=}"); shift ;;
        -h|--help) usage; exit 0 ;;
        *) usage >&2; die "unknown argument: $1" ;;
    esac
done
[ -n "$controller" ] || { usage >&2; die "--controller is required"; }
[ -n "$road" ] || { usage >&2; die "--road is required"; }
# The controllers: every registry entry has an executable NAME_node in halfcar_controller
# (halfcar_composed --write-params checks the names again).
for c in "$controller" "${standby[@]}"; do
    [[ "$c" =~ ^[a-z][a-z0-9_]*$ ]] || die "unknown controller: $c"
done
[[ "$namespace" =~ ^(/[A-Za-z][A-Za-z0-9_]*)+$ ]] \
    || die "--namespace $namespace: expected /NAME[/NAME...] (letters, digits, _)"
NAMESPACE=${namespace%/}
case "$road" in bump|sine|random) ;; *) die "unknown road: $road" ;; esac
[ -z "$params" ] || [ -r "$params" ] || die "--params $params: cannot read the file"
command -v ros2 >/dev/null 2>&1 || die "ros2 not found: source /opt/ros/jazzy/setup.bash and install/setup.bash"

mkdir -p "$out"
name="${controller}_${road}_$(date +%Y%m%d-%H%M%S)"
bag="$out/$name"
params_file="$out/$name.params.yaml"

# One parameter file for the three nodes: preset, duration, then --params (validated here).
gen=(ros2 run halfcar_bringup halfcar_composed --write-params "$params_file"
     --controller "$controller" --road "$road" --namespace "$NAMESPACE" --record)
[ -z "$duration" ] || gen+=(--duration "$duration")
[ -z "$params" ] || gen+=(--params "$params")
for c in "${standby[@]}"; do gen+=(--standby "$c"); done
"${gen[@]}" >/dev/null || exit 2

ros_args=(--ros-args -r "__ns:=$NAMESPACE" --params-file "$params_file")
# Realtime: the three nodes under SCHED_FIFO where the system allows it (1 kHz held while other
# processes compete for the cores); lockstep needs none.  The plant, the clock of the graph, above
# the controller, whose answer is due within the tick, above the road, which runs 200 samples ahead:
# a node never waits for a core held by a less urgent one (docs/ros2.md, "Realtime").
rt_plant=()
rt_controller=()
rt_road=()
rt_recorder=()
if grep -q '^ *mode: realtime' "$params_file"; then
    if chrt -f 20 true 2>/dev/null; then
        rt_plant=(chrt -f 30)
        rt_controller=(chrt -f 25)
        rt_road=(chrt -f 20)
        rt_recorder=(chrt -f 10)
    else
        echo "run_graph.sh: realtime without SCHED_FIFO (not permitted here): normal priority" >&2
    fi
fi
# A node executable's #! names the interpreter colcon ran under (on these machines the shared Jazzy's
# venv, which has no numba: the kernels would run as plain Python, ~100x slower). The nodes run on
# the python3 first on PATH instead when it has numba and rclpy (the README's .venv-ros). numba is
# looked up, not imported: its import takes seconds on a busy machine, before the traps below.
node_python=()
if python3 -c "$NODE_PYTHON_PROBE" >/dev/null 2>&1; then
    node_python=(--prefix "$(command -v python3)")
fi
# The recorder's readers get the graph's QoS (halfcar_plant.qos: reliable, keep-last QUEUE_DEPTH),
# so that it never drops a sample while it falls behind for a moment.
qos_file="$out/$name.recorder_qos.yaml"
: > "$qos_file"
record_topics=()
for topic in "${TOPICS[@]}"; do
    record_topics+=("$NAMESPACE/$topic")
    printf '%s:\n  history: keep_last\n  depth: %d\n  reliability: reliable\n  durability: volatile\n' \
        "$NAMESPACE/$topic" "$QUEUE_DEPTH" >> "$qos_file"
done
# /diagnostics: the standard channel, shared by every graph of the domain (the statuses
# are named by node, halfcar_plant.diagnostics); the recorder takes the publishers' QoS.
[ "$diagnostics" -eq 0 ] || record_topics+=(/diagnostics)

# The field table (what each array of each topic holds, its meaning and unit) in the bag's
# custom data, as halfcar run's bags carry it: halfcar fields BAG prints it.  Compact JSON
# without "=" (ros2 bag record keeps a value only up to a second "=").
fields_data=$(python3 -c 'from halfcar_plant.field_table import record_custom_data as d; print(d())') \
    || die "cannot read the field table (halfcar_plant.field_table): source install/setup.bash"

pids=()
names=()
start() {  # start NAME COMMAND...: in the background, in its own process group (set -m)
    local label=$1
    shift
    # stdin from /dev/null: a background group touching the terminal would be stopped
    # (SIGTTIN/SIGTTOU), and ros2 bag record then keeps its keyboard controls off.
    "$@" </dev/null &
    pids+=("$!")
    names+=("$label")
}

alive() {
    kill -0 "$1" 2>/dev/null
}

stop_group() {  # stop_group PID NAME: SIGINT to its process group, then TERM, then KILL
    local pid=$1 label=$2 i
    alive "$pid" || return 0
    kill -INT -- "-$pid" 2>/dev/null || true
    for i in $(seq 1 100); do
        alive "$pid" || return 0
        sleep 0.1 || true
        [ "$i" -ne 50 ] || { echo "run_graph.sh: $label ignores SIGINT, sending SIGTERM" >&2
                             kill -TERM -- "-$pid" 2>/dev/null || true; }
    done
    echo "run_graph.sh: $label did not stop, killing it" >&2
    kill -KILL -- "-$pid" 2>/dev/null || true
}

interrupted=0
stopped=0
shutdown_all() {  # plant first (it ends at a step boundary), then controller and road, recorder last
    local i
    [ "$stopped" -eq 0 ] || return 0
    stopped=1
    # A second Ctrl-C must not cut the ordered stop short (the recorder last closes the bag).
    trap '' INT
    set +e
    for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
        [ "$i" -ne 0 ] || sleep 0.5   # let the recorder take the last messages
        stop_group "${pids[$i]}" "${names[$i]}"
    done
}
trap 'interrupted=1' INT TERM
trap 'shutdown_all' EXIT

start 'ros2 bag record' "${rt_recorder[@]}" ros2 bag record -s mcap -o "$bag" --qos-profile-overrides-path "$qos_file" \
    --custom-data "$fields_data" --topics "${record_topics[@]}"
start road_node "${rt_road[@]}" ros2 run "${node_python[@]}" road_profile road_node "${ros_args[@]}"
start "${controller}_node" "${rt_controller[@]}" ros2 run "${node_python[@]}" halfcar_controller "${controller}_node" "${ros_args[@]}"
for c in "${standby[@]}"; do
    start "${c}_node" "${rt_controller[@]}" ros2 run "${node_python[@]}" halfcar_controller "${c}_node" \
        "${ros_args[@]}" -- --inactive
done
start plant_node "${rt_plant[@]}" ros2 run "${node_python[@]}" halfcar_plant plant_node "${ros_args[@]}"
plant=$((${#pids[@]} - 1))

failed=''
left=()
while [ "$interrupted" -eq 0 ]; do
    alive "${pids[$plant]}" || break
    for i in 0 1; do   # the recorder and the road must stay
        if ! alive "${pids[$i]}"; then
            failed=${names[$i]}
            break 2
        fi
    done
    for ((i = 2; i < plant; i++)); do   # a controller may leave: a swap, by hand
        if ! alive "${pids[$i]}" && [[ " ${left[*]} " != *" $i "* ]]; then
            left+=("$i")
            echo "run_graph.sh: ${names[$i]} left; the graph runs on (lockstep waits for" \
                 "a controller, realtime falls back to u = 0 after command_timeout)" >&2
        fi
    done
    # Sleep in the background and wait for it: a trapped SIGINT or SIGTERM interrupts the wait
    # builtin at once (a foreground command would first have to finish, or could take the
    # terminal's Ctrl-C itself under set -m).
    sleep 0.2 &
    wait "$!" || true
done

plant_rc=0
if [ "$interrupted" -eq 0 ] && [ -z "$failed" ]; then
    wait "${pids[$plant]}" || plant_rc=$?
fi
shutdown_all
trap - EXIT

if [ -n "$failed" ]; then
    echo "run_graph.sh: $failed exited early; everything stopped" >&2
    exit 1
fi
if [ "$plant_rc" -ne 0 ]; then
    echo "run_graph.sh: plant_node failed (exit $plant_rc)" >&2
    exit "$plant_rc"
fi
[ "$interrupted" -eq 0 ] || echo "run_graph.sh: interrupted; the bag holds every step up to the stop" >&2
echo "bag: $bag"
echo "parameters: $params_file"
python3 -m halfcar_bringup.cli metrics "$bag" --params "$params_file" \
    || echo "run_graph.sh: halfcar metrics failed (the bag is complete)" >&2
