#!/usr/bin/env bash
# Set up a virtual environment (once) and run one job of the project.
#   ./dev.sh demo    the embedded graph comparing the controllers: bags, figures, metrics table
#   ./dev.sh test    the whole test suite (what CI runs)
#   ./dev.sh bench   the benchmarks in benchmarks/
#   ./dev.sh reference   regenerate the reference bags of tests/test_reference_bags.py
#   ./dev.sh shell   a shell with the environment active
# HALFCAR_VENV (default .venv), PYTHON (default python3) and HALFCAR_CONSTRAINTS (a pip constraints
# file, e.g. .ci/numpy-1.26.txt) choose the environment; CI uses them for its second leg.
set -euo pipefail
cd "$(dirname "$0")"
venv=${HALFCAR_VENV:-.venv}
python=${PYTHON:-python3}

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
    [ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --upgrade pip setuptools wheel
    "$venv/bin/python" -m pip install --quiet -r requirements.txt -r requirements-test.txt \
        "${constraints[@]}"
    for pkg in road_profile halfcar_plant halfcar_controller halfcar_bringup; do
        "$venv/bin/python" -m pip install --quiet --no-deps --no-build-isolation -e "src/$pkg"
    done
    echo "$want" > "$stamp"
}

job=${1:-}
[ $# -gt 0 ] && shift
case "$job" in
    demo)  setup
           force=()  # the demo's own bags are replaced on every run
           if "$venv/bin/halfcar" compare --help | grep -q -- '--force'; then force=(--force); fi
           exec "$venv/bin/halfcar" compare --out bags "${force[@]}" "$@" ;;
    test)  setup; exec "$venv/bin/python" -m pytest "$@" ;;
    bench) setup; for b in benchmarks/bench_*.py; do "$venv/bin/python" "$b" "$@"; done ;;
    reference) setup
           case "$venv" in /*) bin=$venv/bin ;; *) bin=$PWD/$venv/bin ;; esac
           HALFCAR="$bin/halfcar" exec bags/reference/make.sh ;;
    shell) setup; exec bash --rcfile <(echo "source $venv/bin/activate") ;;
    *) echo "usage: ./dev.sh {demo|test|bench|reference|shell} [args...]" >&2; exit 2 ;;
esac
