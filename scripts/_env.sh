# Sourced by scripts/*: make sure .venv exists and matches pyproject.toml, then activate it.
# The venv is rebuilt when pyproject.toml changes (its hash is kept inside the venv);
# a venv made with the test extra (which holds lab and fast) serves every other command too.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${ETGOA_VENV:-$ROOT/.venv}"
EXTRAS="${ETGOA_EXTRAS:-}"
hash="$(sha256sum "$ROOT/pyproject.toml" | cut -c1-16)"
have_hash="" have_extras=""
# test first: bash reports a missing file of `read < file` before any 2>/dev/null applies
if [ -f "$VENV/.etgoa-installed" ]; then
  read -r have_hash have_extras < "$VENV/.etgoa-installed" || true
fi
if [ "$have_hash" != "$hash" ] || { [ -n "$EXTRAS" ] && [ "$have_extras" != "$EXTRAS" ] && [ "$have_extras" != "test" ]; }; then
  echo "[etgoa] preparing the virtual environment in $VENV (the first run takes a few minutes)..." >&2
  python3 -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip >&2
  target="$ROOT"
  [ -n "$EXTRAS" ] && target="$ROOT[$EXTRAS]"
  "$VENV/bin/python" -m pip install -q -e "$target" >&2
  echo "$hash $EXTRAS" > "$VENV/.etgoa-installed"
fi
export PATH="$VENV/bin:$PATH"
export MAVLINK20=1
unset PYTHONDONTWRITEBYTECODE  # the generated MAVLink dialect is 2 MB: let Python cache its bytecode
cd "$ROOT"
