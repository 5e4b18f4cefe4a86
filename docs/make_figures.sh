#!/usr/bin/env bash
# Regenerates the README's figures with the tool itself (no hand-made plots).
set -euo pipefail
cd "$(dirname "$0")/.."
tmp="$(mktemp -d)"
resetfx build -o "$tmp/build" -q --samples-c 200000 --samples-verilog 20000
resetfx reproduce -o "$tmp/paper" -q
cp "$tmp/build/analysis/l3_sequences.png" "$tmp/build/compare/fixed_point_hosidf.png" \
   "$tmp/build/compare/wordlength_sweep.png" docs/figures/
cp "$tmp"/build/experiments/*.png docs/figures/ 2>/dev/null || true
cp "$tmp"/paper/*.png docs/figures/ 2>/dev/null || true
cp "$tmp/paper/reproduce.md" docs/reproduce.md
echo "figures in docs/figures/, paper tables in docs/reproduce.md"
