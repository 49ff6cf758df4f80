#!/usr/bin/env bash
# Regenerate the reference bags of tests/test_reference_bags.py: 3 roads x 4 controllers, 0.5 s
# each, nominal car, the default gains of config/controllers.yaml, MCAP with zstd chunks.
#   bags/reference/make.sh        (or: ./dev.sh reference)
# Run it when a controller's output changes on purpose (a new law, new default gains), then
# commit the bags with that change. HALFCAR names the halfcar command (default: the .venv's).
set -euo pipefail
cd "$(dirname "$0")"
halfcar=${HALFCAR:-../../.venv/bin/halfcar}
force=()
if "$halfcar" run --help | grep -q -- '--force'; then
    force=(--force)
fi
for road in bump sine random; do
    for controller in passive pid ipid mfaflc; do
        "$halfcar" run --controller "$controller" --road "$road" --duration 0.5 --out . --quiet \
            "${force[@]}" > /dev/null
        echo "bags/reference/${controller}_${road}: halfcar run --controller $controller" \
             "--road $road --duration 0.5 --out bags/reference --quiet"
    done
done
