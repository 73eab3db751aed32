#!/usr/bin/env bash
# The tables and figures of docs/evaluation.md: pelt-cli evaluate on the three bundled meshes.
# Usage: docs/figures/make_evaluation.sh [PELT_CLI] [WORK_DIR] [SPP]
# Prints the Markdown tables on stdout; writes docs/images/evaluation/MESH-MATERIAL.png (the
# picture, the fur on the true depth, on the same settings' depth, and FLIP's error map).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cli=${1:-$root/build/release/src/cli/pelt-cli}
work=${2:-$(mktemp -d)}
spp=${3:-32}
mkdir -p "$work" "$root/docs/images/evaluation"
for mesh in bunny teddy_bear elephant; do
    if [[ ! -s "$work/$mesh.json" ]]; then
        "$cli" evaluate "$root/tests/data/mesh_$mesh.off" --spp "$spp" --json --out "$work/$mesh" >"$work/$mesh.json.part"
        mv "$work/$mesh.json.part" "$work/$mesh.json"
    fi
    python3 - "$work/$mesh.json" "$mesh" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
name = sys.argv[2].replace("_", " ")
print(f"**{name}** ({j['size']} x {j['size']}, {j['samples_per_pixel']} spp, FLIP at {j['pixels_per_degree']:g} px/deg)\n")
print("| material | depth settings | fur | depth RMSE (px) | FLIP mean | FLIP > 0.05 | FLIP > 0.1 | FLIP > 0.25 | SSIM | settings (sigma_s %, sigma_i %, multiplier, reshape, fall-off %) |")
print("|---|---|---|---|---|---|---|---|---|---|")
floor = {(r["material"], r["fur"]): r for r in j["noise_floor"]}
for r in j["rows"] + j["noise_floor"]:
    d = r["depth"]
    settings = "-" if r["setting"] == "repeat" else \
        f'{d["sigma_spatial_pct"]:.1f}, {d["sigma_intensity_pct"]:.1f}, {d["multiplier"]:.2f}, {d["reshape"]}, {d["boundary_pct"]:g}'
    setting = "noise floor" if r["setting"] == "repeat" else r["setting"]
    rmse = "0 (truth)" if r["setting"] == "repeat" else f'{r["depth_rmse"]:.1f}'
    print(f'| {r["material"]} | {setting} | {r["fur"]} | {rmse} | {r["flip_mean"]:.3f} | {100*r["flip_over_0_05"]:.1f} % | '
          f'{100*r["flip_over_0_1"]:.1f} % | {100*r["flip_over_0_25"]:.1f} % | {r["ssim"]:.3f} | {settings} |')
print()
PY
    for m in lambert phong; do
        d=$work/$mesh
        oiiotool "$d/${m}_picture.png" --ch R,G,B "$d/${m}_short_fur_truth.png" --ch R,G,B "$d/${m}_same_short_fur.png" --ch R,G,B \
                 "$d/${m}_same_short_flip.png" --ch R,G,B --mosaic 4x1 --resize 1024x256 \
                 --eraseattrib ".*" -o "$root/docs/images/evaluation/$mesh-$m.png"
    done
done
