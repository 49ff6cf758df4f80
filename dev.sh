#!/usr/bin/env bash
# Set up a virtual environment (once) and run one job of the project.
#   ./dev.sh demo    the embedded graph comparing the controllers: bags, figures, metrics table
#   ./dev.sh test    the whole test suite (what CI runs)
#   ./dev.sh bench   the benchmarks in benchmarks/
#   ./dev.sh reference   regenerate the reference bags (halfcar regress --update bags/reference)
#   ./dev.sh shell   a shell with the environment active
# HALFCAR_VENV (default .venv), PYTHON (default python3) and HALFCAR_CONSTRAINTS (a pip constraints
# file, e.g. .ci/numpy-1.26.txt) choose the environment; CI uses them for its second leg.
# The set-up says what it does in a few lines; pip's own output goes to $HALFCAR_VENV/setup.log.
set -euo pipefail
cd "$(dirname "$0")"
venv=${HALFCAR_VENV:-.venv}
log=/dev/null
python=${PYTHON:-python3}

say() { echo "dev.sh: $*" >&2; }

# pip and setuptools talk a lot (BuildBackendWarning walls for the editable installs): their
# output goes to $venv/setup.log, and only its tail is shown if a step fails.
quietly() {
    local what=$1; shift
    say "$what"
    if ! "$@" >>"$log" 2>&1; then
        say "failed: $what; the last lines of $log:"
        tail -n 20 "$log" >&2
        exit 1
    fi
}

setup() {
    "$python" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || {
        echo "dev.sh: Python 3.11 or newer is needed (found $("$python" --version 2>&1))" >&2
        exit 1
    }
    local stamp="$venv/.halfcar-installed"
    local want
    local constraints=()
    [ -z "${HALFCAR_CONSTRAINTS:-}" ] || constraints=(-c "$HALFCAR_CONSTRAINTS")
    want=$(cat requirements.txt requirements-test.txt src/*/setup.py ${HALFCAR_CONSTRAINTS:+"$HALFCAR_CONSTRAINTS"} | cksum)
    if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
        return
    fi
    local start=$SECONDS
    [ -x "$venv/bin/python" ] || {
        say "creating $venv ($("$python" --version 2>&1))"
        "$python" -m venv "$venv"
    }
    log="$venv/setup.log"
    : > "$log"
    local pip=("$venv/bin/python" -m pip --disable-pip-version-check --no-input)
    # a current pip: older ones fall back to `setup.py develop`, which the setup.cfg files reject
    quietly "upgrading pip, setuptools and wheel" "${pip[@]}" install --upgrade pip setuptools wheel
    quietly "installing the requirements (numpy, rosbags, mcap, matplotlib, dask, foxglove-sdk, pytest ...)" \
        "${pip[@]}" install -r requirements.txt -r requirements-test.txt "${constraints[@]}"
    # slycot's wheels declare numpy>=2 yet run on numpy 1.26 (requirements.txt says why)
    quietly "installing slycot (SLICOT, for the linear designs) without its dependency list" \
        "${pip[@]}" install --no-deps "slycot>=0.7"
    quietly "installing the six packages in editable mode (src/*)" \
        "${pip[@]}" install --no-deps --no-build-isolation \
        -e src/road_profile -e src/halfcar_plant -e src/halfcar_bags -e src/halfcar_controller -e src/halfcar_bringup -e src/halfcar_gym
    echo "$want" > "$stamp"
    say "ready in $((SECONDS - start)) s: $venv (log: $log)"
}

job=${1:-}
[ $# -gt 0 ] && shift
case "$job" in
    demo)  setup; exec "$venv/bin/halfcar" compare --out bags --force "$@" ;;  # its own bags, anew
    test)  setup; exec "$venv/bin/python" -m pytest "$@" ;;
    bench) setup; for b in benchmarks/bench_*.py; do "$venv/bin/python" "$b" "$@"; done ;;
    reference) setup; exec "$venv/bin/halfcar" regress --update bags/reference "$@" ;;
    shell) setup; exec bash --rcfile <(echo "source $venv/bin/activate") ;;
    *) echo "usage: ./dev.sh {demo|test|bench|reference|shell} [args...]" >&2; exit 2 ;;
esac
