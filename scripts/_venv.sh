# Sourced by the set-up scripts: create .venv if missing and install the project into it.
# Usage: source scripts/_venv.sh [EXTRAS]   (EXTRAS like "dev" or "dev,bench")
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
extras="${1:-}"
spec="."
[ -n "$extras" ] && spec=".[${extras}]"
# Re-install only when pyproject.toml changed since the last install (fast reruns).
stamp=".venv/.dentfair-installed-${extras:-base}"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e "$spec"
  touch "$stamp"
fi
