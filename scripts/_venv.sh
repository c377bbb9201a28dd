# Sourced by scripts/main.sh and scripts/test.sh: create or reuse ./.venv and
# install qorl (editable) with the given extras when pyproject.toml changed.
# The venv is made with $PYTHON (default: python3), which must be Python >= 3.11; a
# .venv made with another Python (or a broken one) is rebuilt.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$here/.venv"
extras="${1:-}"
python="${PYTHON:-python3}"
_qorl_python_ok() {
  "$1" -c 'import sys; raise SystemExit(sys.version_info < (3, 11))' >/dev/null 2>&1
}
if [ -e "$venv" ] && ! _qorl_python_ok "$venv/bin/python"; then
  found="$("$venv/bin/python" -c 'import sys; print(sys.version.split()[0])' 2>/dev/null \
    || echo 'no working python')"
  echo "scripts: $venv has Python $found, qorl needs >= 3.11: rebuilding it" >&2
  rm -rf "$venv"
fi
if [ ! -x "$venv/bin/python" ]; then
  if ! _qorl_python_ok "$python"; then
    have="$("$python" --version 2>&1 | head -n 1 || true)"
    echo "scripts: '$python' is not Python >= 3.11 (${have:-not found}); install one, or" \
      "point PYTHON at it, e.g. PYTHON=python3.12 bash scripts/test.sh" >&2
    exit 2
  fi
  "$python" -m venv "$venv"
fi
stamp="$venv/.qorl-installed${extras:+-$extras}"
if [ ! -f "$stamp" ] || [ "$here/pyproject.toml" -nt "$stamp" ]; then
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet -e "$here${extras:+[$extras]}"
  touch "$stamp"
fi
export PATH="$venv/bin:$PATH"
cd "$here"
