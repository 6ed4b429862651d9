#!/usr/bin/env bash
# Demo: fix the committed bending-neck sample stage and show what was done.
# Writes demo_out/neck.fix.usdc (the override layer), demo_out/neck.composed.usda (a stage
# with subLayers [override, input]) and demo_out/report/ (report.json, report.html).
source "$(dirname "$0")/_venv.sh"
stage="${1:-sample_stages/neck.usda}"
out=demo_out
mkdir -p "$out"
.venv/bin/dentfair inspect "$stage"
echo
.venv/bin/dentfair fix "$stage" -o "$out/neck.fix.usdc" --stage "$out/neck.composed.usda" \
  --report "$out/report"
echo
.venv/bin/python - "$out/report/report.json" <<'PY'
import json, sys
data = json.load(open(sys.argv[1]))
for mesh, rows in data["meshes"].items():
    print(f"{mesh}: {len(rows)} frames processed")
    print("  seeds per frame:", " ".join(str(r["n_seeds"]) for r in rows))
    big = max(rows, key=lambda r: r["max_correction"])
    print(f"  largest correction: {big['max_correction']:.4f} (stage units) at frame {big['frame']:g}")
PY
echo
echo "Files:"
echo "  override layer : $out/neck.fix.usdc"
echo "  composed stage : $out/neck.composed.usda  (open it in usdview to compare with $stage)"
echo "  report         : $out/report/report.html"
