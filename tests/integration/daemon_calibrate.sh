#!/bin/sh
# The alpha references (paper §5: object-free images of every backdrop from
# every viewpoint, taken once after calibration and kept for later scans):
# a scan before any calibration is refused with what to run; `scanctl
# calibrate` on the empty rig (`scansim serve --scene none`) writes
# references/<plan>/p<pos>/c<cam>/backdrop-<k>-ref.exr and references.json,
# whose radiance is `scansim render --scene none` of that rig state within
# the noise model; the scan then links them into every viewpoint, whose
# captures.json loads and fits; a damaged or mismatched index is refused;
# allow_no_references scans without them, skipping the alpha fits.
T_NAME=daemon_calibrate
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
[ -x "$BIN/scanfit" ] || cp "$PWD/$BUILD/bin/scanfit" "$BIN/scanfit" || exit 1
vt_small_plan
# two backdrops, so index and file checks see more than one
jq '.alpha.backdrops += [{"wavelength_px": 61, "direction": [0.6, 0.8], "phase": 1.0472}]' \
    "$W/plans/small.json" > "$W/plans/small.json.new" && mv "$W/plans/small.json.new" "$W/plans/small.json"
R=$W/spool/references/small

# the empty rig: a scan is refused (no references yet), the calibration runs
vt_sim_start "$W/plans/small.json" --scene none
vt_conf
vt_daemon_start
out=$(ctl start small 2>&1); rc=$?
[ $rc -eq 1 ] && echo "$out" | grep -q 'no reference images for plan small: run `scanctl calibrate small` with the turntable empty' &&
    ok scan_without_references_refused || fail scan_without_references_refused "rc $rc: $out"
[ -z "$(ls "$W/spool" | grep -- -small)" ] && ok refused_scan_left_nothing || fail refused_scan_left_nothing
out=$(ctl calibrate small) && echo "$out" | grep -q "references in $R" && ok calibrate_started || fail calibrate_started "$out"
timeout 300 "$BIN/scanctl" --socket "$W/ctl.sock" watch > "$W/watch.out" 2>&1 && grep -q done "$W/watch.out" &&
    ok calibrate_watch_done || { fail calibrate_watch_done; tail -3 "$W/watch.out"; }
st=$(ctl status --json)
[ "$(echo "$st" | jq -r '"\(.kind) \(.state) \(.images_captured) \(.images_expected) \(.steps_total)"')" = "calibration done 24 24 4" ] &&
    ok calibrate_status || fail calibrate_status "$(echo "$st" | jq -c '{kind, state, images_captured, images_expected, steps_total}')"
ctl status | grep -q "^calibration: .*alpha references in $R" && ok scanctl_status_calibration || fail scanctl_status_calibration
n=$(find "$R" -name 'backdrop-*-ref.exr' | wc -l)
[ "$n" -eq 24 ] && [ -f "$R/p001/c5/backdrop-1-ref.exr" ] && ok reference_files || fail reference_files "$n files"
[ -z "$(find "$R" -name '*.tmp')" ] && [ -s "$R/journal" ] && ok journaled_no_temp_files || fail journaled_no_temp_files
[ "$(jq -r '"\(.format) \(.plan) \(.turntable.positions) \(.cameras | length) \(.backdrops | length) \(.files)"' "$R/references.json")" = \
  "vitrine-references small 2 6 2 24" ] && ok references_index || fail references_index "$(jq -c . "$R/references.json")"
[ -z "$(find "$W/spool" -name captures.json)" ] && ok calibration_writes_no_capture_sets || fail calibration_writes_no_capture_sets
vt_daemon_stop
vt_sim_stop

# radiance of a reference against the simulator's truth of the empty rig in that state
bd="sinusoid:wavelength=61:dir=0.6,0.8:phase=1.0472:c0=0,0,0:c1=1,1,1"
for scene in none beer; do
    "$BIN/scansim" render --scene $scene --size "$SIZE" --spp 4 --spp-edge 4 --cache "$W/cache" \
        --camera 2 --turntable-deg 45 --pattern "$bd" --pattern-bottom "$bd" \
        --out "$W/truth-$scene.exr" >/dev/null 2>&1
done
p=$("$BIN/scansim" compare "$R/p001/c2/backdrop-1-ref.exr" "$W/truth-none.exr" | sed -n 's/.*psnr_db \([0-9.]*\).*/\1/p')
q=$("$BIN/scansim" compare "$R/p001/c2/backdrop-1-ref.exr" "$W/truth-beer.exr" | sed -n 's/.*psnr_db \([0-9.]*\).*/\1/p')
echo "    reference vs empty-rig truth: PSNR $p dB (vs the rig with the beer glass: $q dB)"
[ -n "$p" ] && [ -n "$q" ] && [ "$(echo "$p > 30 && $p > $q + 5" | bc)" = 1 ] &&
    ok reference_radiance_matches_empty_rig || fail reference_radiance_matches_empty_rig "psnr $p / $q"

# the scan with the object: references linked into every alpha viewpoint
vt_sim_start "$W/plans/small.json"
vt_daemon_start
out=$(ctl start small) && ok scan_start || fail scan_start "$out"
vt_wait_state 'done|faulted|aborted' 300 | grep -qx done && ok scan_done || fail scan_done "$(status_field pause_reason)"
[ "$(status_field alpha_references)" = linked ] && ok status_references_linked || fail status_references_linked
S=$(ls -d "$W"/spool/*-small | head -n1)
bad=0 vps=0
for cs in $(find "$S/captures" -name captures.json); do
    d=$(dirname "$cs") vps=$((vps + 1))
    rel=${d#"$S/captures/"}
    for k in 0 1; do
        f=$d/backdrop-$k-ref.exr
        [ -f "$f" ] && [ "$(stat -c %i "$f")" = "$(stat -c %i "$R/$rel/backdrop-$k-ref.exr")" ] || bad=$((bad + 1))
    done
    [ "$(jq '[.images[] | select(.kind == "backdrop") | .reference] | length' "$cs")" = 2 ] || bad=$((bad + 1))
done
[ $vps -eq 12 ] && [ $bad -eq 0 ] && ok references_hard_linked || fail references_hard_linked "$vps viewpoints, $bad bad"
"$BIN/scanfit" alpha "$S/captures/p001/c0" --out "$W/fit" > "$W/fit.out" 2>&1 && [ -f "$W/fit/alpha.exr" ] &&
    ok viewpoint_loads_and_fits || fail viewpoint_loads_and_fits "$(tail -2 "$W/fit.out")"

# a damaged index, then one of other backdrops: refused, saying so
cp "$R/references.json" "$W/references.json.good"
head -c 100 "$W/references.json.good" > "$R/references.json"
out=$(ctl start small 2>&1); rc=$?
[ $rc -eq 1 ] && echo "$out" | grep -q "reference index $R/references.json is damaged" && echo "$out" | grep -q "scanctl calibrate small" &&
    ok damaged_index_refused || fail damaged_index_refused "rc $rc: $out"
jq '.format = "something-else"' "$W/references.json.good" > "$R/references.json"
out=$(ctl start small 2>&1); rc=$?
[ $rc -eq 1 ] && echo "$out" | grep -q "is damaged" && ok foreign_index_refused || fail foreign_index_refused "rc $rc: $out"
cp "$W/references.json.good" "$R/references.json"
jq '.alpha.backdrops[1].wavelength_px = 62' "$W/plans/small.json" > "$W/plans/small2.json"
out=$(ctl start "$W/plans/small2.json" 2>&1); rc=$?
[ $rc -eq 1 ] && echo "$out" | grep -q "reference images for plan small do not match it (backdrops" &&
    echo "$out" | grep -q "scanctl calibrate $W/plans/small2.json" && ok mismatched_backdrops_refused || fail mismatched_backdrops_refused "rc $rc: $out"
rm "$R/p001/c3/backdrop-0-ref.exr"
out=$(ctl start small 2>&1); rc=$?
[ $rc -eq 1 ] && echo "$out" | grep -q "reference image $R/p001/c3/backdrop-0-ref.exr is missing" &&
    ok missing_reference_file_refused || fail missing_reference_file_refused "rc $rc: $out"
[ "$(ls -d "$W"/spool/*-small | wc -l)" -eq 1 ] && ok refusals_left_nothing || fail refusals_left_nothing
vt_daemon_stop

# allowed by the config: the scan runs without references and skips the alpha fits
vt_conf "allow_no_references = yes" "workers = 1"
vt_daemon_start
out=$(ctl start small) && ok scan_allowed_without_references || fail scan_allowed_without_references "$out"
vt_wait_state 'done|faulted|aborted' 300 | grep -qx done && ok scan_without_references_done || fail scan_without_references_done
[ "$(status_field alpha_references)" = none ] && ok status_references_none || fail status_references_none
S2=$(ls -d "$W"/spool/*-small | sort | tail -n1)
[ "$S2" != "$S" ] && [ -z "$(find "$S2/captures" -name 'backdrop-*-ref.exr')" ] &&
    [ -z "$(jq -r '.images[] | select(.kind == "backdrop") | .file' $(find "$S2/captures" -name captures.json))" ] &&
    ok capture_sets_without_backdrops || fail capture_sets_without_backdrops
i=0
while [ $i -lt 600 ]; do
    j=$(ctl status --json | jq -c .jobs)
    [ "$(echo "$j" | jq '.queued + .running')" = 0 ] && break
    sleep 0.1; i=$((i + 1))
done
# 12 viewpoints: pca each, envmatte on the 6 that took sweeps (alpha skipped: no backdrops)
[ "$(echo "$j" | jq '.done')" = 18 ] && [ "$(echo "$j" | jq '.failed')" = 0 ] && ok alpha_fits_skipped || fail alpha_fits_skipped "$j"
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
