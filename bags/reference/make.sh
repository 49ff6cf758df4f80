#!/usr/bin/env bash
# Regenerate the reference bags of tests/test_reference_bags.py (3 roads x 4 controllers, 0.5 s
# each, nominal car, the default gains of today's controllers) in place:
#   bags/reference/make.sh        (or: ./dev.sh reference, or: halfcar regress --update bags/reference)
# Each bag is rerun from its own metadata (controller, road, duration, car, road parameters) and a
# line says whether it came out identical or how far its forces moved. Run it when a controller's
# output changes on purpose, review the lines, then commit the bags with that change (docs/cli.md,
# "Regression against bags"). A new bag is made with halfcar run --duration 0.5 --out bags/reference.
# HALFCAR names the halfcar command (default: the .venv's).
set -euo pipefail
cd "$(dirname "$0")"
exec "${HALFCAR:-../../.venv/bin/halfcar}" regress --update . "$@"
