#!/bin/sh
# The fitting stages end to end on a scansim capture set with ground truth
# (issue 5): scanfit all on glass-sphere at 160x120 (128 sweeps, 12 light
# images), alpha IoU against true coverage, composite PSNR against the true
# transport on held-out backdrops, no non-finite value in any output, PCA
# within its bound, and clear errors on damaged capture sets. Then (issue 17 G)
# a capture set of beer at 40x30 (tests/plans/demo4.json: it shoots a white
# image, which the demo plan leaves out) with one NaN or +Inf put into an
# image of each kind in turn (test_exrio --poke): every stage that reads that
# image fails, naming the file, the pixel and the channel; no stage reads the
# white image, and with a NaN in it every output stays finite.
set -u
BUILD=${BUILD:-build}
B=$BUILD/bin
H=$BUILD/bench/bench_fit
T=$(mktemp -d "${TMPDIR:-/tmp}/vt-fit-XXXXXX")
trap 'rm -rf "$T"' EXIT INT TERM
fails=0
ok() { echo "ok fit_scansim/$1"; }
fail() { echo "FAIL fit_scansim/$1${2:+: $2}"; fails=$((fails + 1)); }
check() { # name, condition (awk expression on $v), value
    if awk -v v="$3" "BEGIN {exit !($2)}"; then ok "$1 ($3)"; else fail "$1" "$3 fails $2"; fi
}
for t in "$B/scansim" "$B/scanfit" "$H"; do
    [ -x "$t" ] || { fail setup "$t missing"; exit 1; }
done

cat >"$T/plan.json" <<'EOF'
{"format": "vitrine-scan-plan", "version": 1, "name": "fit-test",
 "turntable": {"positions": 1, "start_deg": 0, "step_deg": 90},
 "exposure": {"bracket_us": [2000, 8000, 32000, 128000], "single_us": 8000, "hdr": true, "gain_db": 0},
 "alpha": {"cameras": [0], "monitor": "all", "hdr": false, "backdrops": [
   {"wavelength_px": 37, "direction": [1, 0], "phase": 0, "colors": [[0, 0, 0], [1, 1, 1]]},
   {"wavelength_px": 61, "direction": [0.6, 0.8], "phase": 1.0472, "colors": [[0, 0, 0], [1, 1, 1]]},
   {"wavelength_px": 97, "direction": [0, 1], "phase": 2.0944, "colors": [[0, 0, 0], [1, 1, 1]]}]},
 "envmatte": {"cameras": [0], "monitor": "back", "hdr": true, "black": true, "white": false,
   "sweeps": [{"name": "h", "direction": [1, 0], "count": 48, "sigma_px": 10},
              {"name": "v", "direction": [0, 1], "count": 27, "sigma_px": 10},
              {"name": "d", "direction": [0.7071067811865476, 0.7071067811865476], "count": 53, "sigma_px": 10}]},
 "reflectance": {"cameras": [0], "hdr": true, "rotations": 3, "rotation_step_deg": 24, "lights": [0, 1, 2, 3]},
 "keep": {"raw_exposures": false}, "output": {"tile_px": 64}}
EOF
common="--scene glass-sphere --camera 0 --turntable-deg 0 --size 160x120 --cache $T/cache"
if "$B/scansim" capture-set $common --plan "$T/plan.json" --out "$T/cs" --noiseless >"$T/log" 2>&1 &&
    "$B/scansim" truth $common --out "$T/truth" >>"$T/log" 2>&1; then
    ok capture_set
else
    fail capture_set "$(tail -n 3 "$T/log")"; exit 1
fi

if "$B/scanfit" all "$T/cs" --out "$T/fit" >"$T/fit.log" 2>&1 &&
    [ -f "$T/fit/alpha.exr" ] && [ -f "$T/fit/fg.exr" ] && [ -f "$T/fit/envmatte.exr" ] &&
    [ -f "$T/fit/envmatte.json" ] && [ -f "$T/fit/pca.bin" ]; then
    ok outputs
else
    fail outputs "$(cat "$T/fit.log")"; exit 1
fi
sed 's/^/    /' "$T/fit.log"

iou=$("$H" alpha "$T/fit/alpha.exr" "$T/truth/alpha.exr" | awk '$1 == "iou" {print $2}')
check alpha_iou "v >= 0.95" "${iou:-0}"

mkdir -p "$T/bd" && "$H" backdrops "$T/bd" 960 540 || fail backdrops
for bd in smooth:35 texture:22; do
    n=${bd%%:*} min=${bd#*:}
    if "$B/scansim" render $common --pattern "image:$T/bd/$n.exr" --out "$T/truth/comp-$n.exr" \
        >>"$T/log" 2>&1 &&
        "$B/scanfit" composite "$T/fit" --backdrop "$T/bd/$n.exr" --out "$T/fit/comp-$n.exr" \
            >>"$T/log" 2>&1; then
        p=$("$H" psnr "$T/fit/comp-$n.exr" "$T/truth/comp-$n.exr" "$T/fit/alpha.exr" |
            awk '{print $2}')
        check "composite_psnr_$n" "v >= $min" "${p:-0}"
    else
        fail "composite_$n" "$(tail -n 2 "$T/log")"
    fi
done

if "$H" finite "$T"/fit/*.exr >"$T/finite.log" 2>&1; then ok finite; else fail finite "$(grep -v ' 0 of' "$T/finite.log")"; fi

over=$(sed -n 's/.* \([0-9]*\) blocks over the bound.*/\1/p' "$T/fit.log")
check pca_bound "v == 0" "${over:-missing}"

# damaged capture sets: each must fail with a message naming the fault
damage() { # name, expected message fragment, python edit of captures.json (or shell)
    rm -rf "$T/bad"; cp -r "$T/cs" "$T/bad"
    sh -c "$3" || { fail "damaged_$1" "could not damage"; return; }
    if "$B/scanfit" envmatte "$T/bad" --out "$T/badfit" >"$T/bad.log" 2>&1; then
        fail "damaged_$1" "scanfit succeeded"
    elif grep -q "$2" "$T/bad.log"; then
        ok "damaged_$1"
    else
        fail "damaged_$1" "message: $(cat "$T/bad.log")"
    fi
}
damage missing_file "sweep-h-003" "rm $T/bad/sweep-h-003.exr"
damage no_sigma "sigma_px" "sed -i '0,/\"sigma_px\": [0-9.]*,\{0,1\}/s///' $T/bad/captures.json"
damage duplicate_offset "same direction and offset" \
    "python3 - $T/bad/captures.json <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
sw = [i for i in d['images'] if i['kind'] == 'sweep']
sw[1]['offset_px'] = sw[0]['offset_px']
json.dump(d, open(sys.argv[1], 'w'))
PY"
damage wrong_size "sweep-v-002" \
    "cp $T/bd/smooth.exr $T/bad/sweep-v-002.exr"
if "$B/scanfit" composite "$T/nowhere" --backdrop "$T/bd/smooth.exr" --out "$T/x.exr" >"$T/bad.log" 2>&1; then
    fail composite_missing_fit "succeeded"
elif grep -q "nowhere" "$T/bad.log"; then ok composite_missing_fit; else fail composite_missing_fit "$(cat "$T/bad.log")"; fi

# numeric options: strict (lib/cliarg.h), usage errors (exit 2) naming the option
for o in "--alpha-t nan" "--rms inf" "--rms -0.01" "--n-e -1" "--lobes 1.5" "--max-iter 1e9" \
    "--threads 99999999999999999999" "--sweep-step 2x" "--directions 0x3"; do
    "$B/scanfit" all "$T/cs" --out "$T/usage" $o >"$T/usage.log" 2>&1
    st=$?
    if [ $st -eq 2 ] && grep -qF "scanfit: $o:" "$T/usage.log"; then
        ok "usage_${o%% *}_${o#* }"
    else
        fail "usage_${o%% *}_${o#* }" "exit $st: $(head -n 1 "$T/usage.log")"
    fi
done

# non-finite input: file kind, the stages that read it
P=$BUILD/tests/test_exrio
if ! "$B/scansim" capture-set --scene beer --camera 0 --turntable-deg 0 --plan tests/plans/demo4.json \
    --size 40x30 --out "$T/nf" --cache "$T/cache" >"$T/nf.log" 2>&1; then
    fail nonfinite_capture_set "$(tail -n 2 "$T/nf.log")"
else
    for spec in black.exr:envmatte sweep-v-002.exr:envmatte backdrop-1.exr:alpha \
        backdrop-2-ref.exr:alpha light-01-2.exr:pca; do
        f=${spec%%:*} stage=${spec#*:}
        for v in nan inf; do
            case $v in nan) what=NaN ;; *) what=+Inf ;; esac
            rm -rf "$T/bad" "$T/badfit"; cp -r "$T/nf" "$T/bad"
            if ! "$P" --poke "$T/bad/$f" 20 15 G $v >"$T/bad.log" 2>&1; then
                fail "nonfinite_${f%.exr}_$v" "poke: $(cat "$T/bad.log")"; continue
            fi
            want="$T/bad/$f: pixel (20, 15) channel G is $what"
            for st in "$stage" all; do
                if "$B/scanfit" "$st" "$T/bad" --out "$T/badfit" >"$T/bad.log" 2>&1; then
                    fail "nonfinite_${f%.exr}_${v}_$st" "scanfit $st succeeded"
                elif grep -qF "$want" "$T/bad.log"; then
                    ok "nonfinite_${f%.exr}_${v}_$st"
                else
                    fail "nonfinite_${f%.exr}_${v}_$st" "message: $(cat "$T/bad.log")"
                fi
            done
        done
    done
    rm -rf "$T/bad" "$T/badfit"; cp -r "$T/nf" "$T/bad"
    if "$P" --poke "$T/bad/white.exr" 20 15 G nan >"$T/bad.log" 2>&1 &&
        "$B/scanfit" all "$T/bad" --out "$T/badfit" >>"$T/bad.log" 2>&1 &&
        "$H" finite "$T"/badfit/*.exr >>"$T/bad.log" 2>&1; then
        ok nonfinite_white_unread
    else
        fail nonfinite_white_unread "$(tail -n 2 "$T/bad.log")"
    fi
fi
[ $fails -eq 0 ]
