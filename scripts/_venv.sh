# Sourced by scripts/main.sh and scripts/test.sh: create or reuse ./.venv and
# install qorl (editable) with the given extras when pyproject.toml changed.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$here/.venv"
extras="${1:-}"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
stamp="$venv/.qorl-installed${extras:+-$extras}"
if [ ! -f "$stamp" ] || [ "$here/pyproject.toml" -nt "$stamp" ]; then
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet -e "$here${extras:+[$extras]}"
  touch "$stamp"
fi
export PATH="$venv/bin:$PATH"
cd "$here"
