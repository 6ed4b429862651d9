#!/usr/bin/env bash
# Regenerate the DentFairAPI schema after DentFairOptions changed:
#   1. scripts/gen_schema.py writes schemas/schema.usda from the dataclass;
#   2. usdGenSchema (ships in usd-core, needs jinja2 from the dev extra) writes
#      schemas/generatedSchema.usda and schemas/plugInfo.json (codeless: skipCodeGeneration).
# Usage: scripts/gen_schema.sh [--check]   (--check: exit 1 if the committed files are stale)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${PYTHON:-$root/.venv/bin/python}"
[ -x "$py" ] || py=python3
cd "$root"
if [ "${1:-}" = "--check" ]; then
  tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
  "$py" -c "import sys; sys.path.insert(0, 'scripts'); from gen_schema import schema_source; \
print(schema_source(), end='')" > "$tmp/schema.usda"
  cmp -s "$tmp/schema.usda" schemas/schema.usda || { echo "schemas/schema.usda is stale"; exit 1; }
  cd schemas && exec "$py" -m pxr.Usd.usdGenSchema --quiet --validate schema.usda .
fi
"$py" scripts/gen_schema.py
cd schemas
"$py" -m pxr.Usd.usdGenSchema --quiet schema.usda .
echo "regenerated schemas/generatedSchema.usda and schemas/plugInfo.json"
