#!/usr/bin/env bash
# The main job: reproduce the paper's simulation experiment (Fig. 2b, 2c) on CupFinder.
# Extra arguments are passed to `qorl reproduce`.
set -euo pipefail
source "$(dirname "$0")/_venv.sh" ""
exec qorl reproduce --out results "$@"
