#!/usr/bin/env bash
# Regenerate schemas/generatedSchema.usda (and check plugInfo.json) from schemas/schema.usda.
# usdGenSchema ships in usd-core and needs jinja2 (in the dev extra). The schema is codeless
# (skipCodeGeneration), so only generatedSchema.usda and plugInfo.json are written.
# Usage: scripts/gen_schema.sh [--check]   (--check: fail if the generated files are stale)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${PYTHON:-$root/.venv/bin/python}"
[ -x "$py" ] || py=python3
cd "$root/schemas"
if [ "${1:-}" = "--check" ]; then
  exec "$py" -m pxr.Usd.usdGenSchema --validate schema.usda .
fi
"$py" -m pxr.Usd.usdGenSchema schema.usda .
