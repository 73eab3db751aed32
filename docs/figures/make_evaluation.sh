#!/usr/bin/env bash
# The tables and figures of docs/evaluation.md: pelt-cli evaluate on the three bundled meshes.
# Usage: docs/figures/make_evaluation.sh [PELT_CLI] [WORK_DIR] [SPP] [TAG] [EVALUATE OPTIONS...]
#   docs/figures/make_evaluation.sh                                    the main tables (32 spp, upper-left light, the whole meshes)
#   docs/figures/make_evaluation.sh "" WORK_DIR 64 frontal-relief --relief 0.25 --light 0,0,1 --ruler   (and a summary table)
# Prints the Markdown tables on stdout; writes docs/images/evaluation/MESH[-TAG]-MATERIAL.png (the
# picture, the fur on the true depth, on the same settings' depth, and FLIP's error map; with a
# tag: the picture, the fur on the true depth, on the best settings' depth, and FLIP's error maps
# of the same and of the best settings).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cli=${1:-$root/build/release/src/cli/pelt-cli}
work=${2:-$(mktemp -d)}
spp=${3:-32}
tag=${4:-}
shift $(( $# < 4 ? $# : 4 ))
mkdir -p "$work" "$root/docs/images/evaluation"
for mesh in bunny teddy_bear elephant; do
    if [[ ! -s "$work/$mesh.json" ]]; then
        "$cli" evaluate "$root/tests/data/mesh_$mesh.off" --spp "$spp" "$@" --json --out "$work/$mesh" >"$work/$mesh.json.part"
        mv "$work/$mesh.json.part" "$work/$mesh.json"
    fi
    python3 - "$work/$mesh.json" "$mesh" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
name = sys.argv[2].replace("_", " ")
light = ", ".join(f"{v:.2f}" for v in j["light"])
print(f"**{name}** ({j['size']} x {j['size']}, {j['samples_per_pixel']} spp, FLIP at {j['pixels_per_degree']:g} px/deg, "
      f"light ({light}), relief {j['relief']:g}; interior: {j['interior_pct']:g} % of the side inside the silhouette)\n")
print("| material | depth settings | fur | depth RMSE (px) | FLIP mean | FLIP > 0.05 | FLIP > 0.1 | FLIP > 0.25 | interior: FLIP > 0.1 | SSIM | settings (sigma_s %, sigma_i %, multiplier, reshape, fall-off %) |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for r in j["rows"] + j["noise_floor"] + j.get("ruler", []):
    d = r["depth"]
    if r["setting"] == "repeat":
        setting, settings, rmse = "noise floor", "another render seed", "0 (truth)"
    elif r["setting"] == "ruler":
        setting, settings, rmse = "ruler", r["ruler"], f'{r["depth_rmse"]:.2f}'
    else:
        setting, rmse = r["setting"], f'{r["depth_rmse"]:.1f}'
        settings = f'{d["sigma_spatial_pct"]:.1f}, {d["sigma_intensity_pct"]:.1f}, {d["multiplier"]:.3g}, {d["reshape"]}, {d["boundary_pct"]:g}'
    print(f'| {r["material"]} | {setting} | {r["fur"]} | {rmse} | {r["flip_mean"]:.3f} | {100*r["flip_over_0_05"]:.1f} % | '
          f'{100*r["flip_over_0_1"]:.1f} % | {100*r["flip_over_0_25"]:.1f} % | {100*r["interior_flip_over_0_1"]:.1f} % | {r["ssim"]:.3f} | {settings} |')
print()
PY
    for m in lambert phong; do
        d=$work/$mesh
        [[ -s "$d/${m}_picture.png" ]] || continue
        if [[ -z "$tag" ]]; then
            oiiotool "$d/${m}_picture.png" --ch R,G,B "$d/${m}_short_fur_truth.png" --ch R,G,B "$d/${m}_same_short_fur.png" --ch R,G,B \
                     "$d/${m}_same_short_flip.png" --ch R,G,B --mosaic 4x1 --resize 1024x256 \
                     --eraseattrib ".*" -o "$root/docs/images/evaluation/$mesh-$m.png"
        else
            oiiotool "$d/${m}_picture.png" --ch R,G,B "$d/${m}_short_fur_truth.png" --ch R,G,B "$d/${m}_best_short_fur.png" --ch R,G,B \
                     "$d/${m}_same_short_flip.png" --ch R,G,B "$d/${m}_best_short_flip.png" --ch R,G,B --mosaic 5x1 --resize 1280x256 \
                     --eraseattrib ".*" -o "$root/docs/images/evaluation/$mesh-$tag-$m.png"
        fi
    done
done
# With a tag, also one row per mesh and material: the short and long fur's shares above FLIP 0.1
# (the interior's in brackets) and SSIM, the floor, the ruler, the depth errors and settings.
if [[ -n "$tag" ]]; then
    python3 - "$work/bunny.json" "$work/teddy_bear.json" "$work/elephant.json" <<'PY'
import json,sys
# condensed: per mesh, per material: short same, short best, long same, long best: >0.1 (interior), SSIM; floor short; ruler x0.9 / x0.75 / smoothed short
print("| mesh | material | short, same | short, best | long, same | long, best | floor (short) | ruler, short: x 0.9 / x 0.75 / smoothed 1 % | depth RMSE same / best (px) | best settings |")
print("|---|---|---|---|---|---|---|---|---|---|")
for f in sys.argv[1:]:
    j = json.load(open(f))
    mesh = f.split('/')[-1].replace('.json', '').replace('_', ' ')
    mats=[]
    for r in j['rows']:
        if r['material'] not in mats: mats.append(r['material'])
    def get(lst,m,s,fur,ruler=None):
        for r in lst:
            if r['material']==m and r['setting']==s and r['fur']==fur and (ruler is None or r.get('ruler')==ruler): return r
    def cell(r): return f"{100*r['flip_over_0_1']:.1f} % ({100*r['interior_flip_over_0_1']:.1f} %), {r['ssim']:.2f}" if r else "-"
    for m in mats:
        fl=get(j['noise_floor'],m,'repeat','short')
        ru=[get(j.get('ruler',[]),m,'ruler','short',w) for w in ('depth x 0.9','depth x 0.75','depth smoothed 1 %')]
        rus=" / ".join(f"{100*r['flip_over_0_1']:.1f} ({100*r['interior_flip_over_0_1']:.1f})" for r in ru if r) or "-"
        b=get(j['rows'],m,'best','short')['depth']
        bs=f"{b['sigma_spatial_pct']:.1f}, {b['sigma_intensity_pct']:.1f}, {b['multiplier']:.3g}, {b['reshape']}, {b['boundary_pct']:g}"
        print(f"| {mesh} | {m} | {cell(get(j['rows'],m,'same','short'))} | {cell(get(j['rows'],m,'best','short'))} | {cell(get(j['rows'],m,'same','long'))} | {cell(get(j['rows'],m,'best','long'))} | {cell(fl)} | {rus} | {get(j['rows'],m,'same','short')['depth_rmse']:.1f} / {get(j['rows'],m,'best','short')['depth_rmse']:.1f} | {bs} |")
PY
fi
