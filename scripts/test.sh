#!/usr/bin/env bash
# The whole test suite: lint, type check, tests. Extra arguments go to pytest.
set -euo pipefail
source "$(dirname "$0")/_venv.sh" "dev"
ruff check src tests bench examples
ruff format --check src tests bench examples
mypy
set +e
python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests: treating as a failure" >&2
  exit 1
fi
exit "$rc"
