#!/bin/sh
# A demo-sized plan end to end (tests/plans/demo4.json: the demo plan before
# issue 14, 4 positions x 6 cameras, whose counts this test checks; `make
# demo` runs etc/plans/demo.json itself): scansim serve + scannerd in a private network
# namespace; `scanctl watch` follows the scan to its end; the spool holds
# every capture the plan names, each a readable tiled half EXR whose radiance
# matches scansim's truth for that rig state within the noise model, plus a
# captures.json per viewpoint, with the alpha references of a calibration run
# on the empty rig linked in, so that every viewpoint loads (cs_load).
T_NAME=daemon_demo
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
cp tests/plans/demo4.json "$W/plans/"
vt_calibrate tests/plans/demo4.json demo4
vt_sim_start tests/plans/demo4.json
vt_conf
vt_daemon_start

out=$(ctl start demo4) && ok start || fail start "$out"
timeout 600 "$BIN/scanctl" --socket "$W/ctl.sock" watch > "$W/watch.out" 2>&1
rc=$?
[ $rc -eq 0 ] && grep -q "done" "$W/watch.out" && ok watch_exits_done || { fail watch_exits_done "rc $rc"; tail -5 "$W/watch.out"; }
grep -q "ETA" "$W/watch.out" && ok watch_shows_eta || fail watch_shows_eta

vt_check_all_captures all_captures demo4 1320
n_cs=$(find "$S/captures" -name captures.json | wc -l)
[ "$n_cs" -eq 24 ] && ok captures_json_per_viewpoint || fail captures_json_per_viewpoint "$n_cs"
# the fitting jobs of every viewpoint run after its capture set: all alpha fits
# succeed now that the references are there (bounded wait on the counts)
i=0
while [ $i -lt 1200 ]; do
    j=$(ctl status --json | jq -c .jobs)
    [ "$(echo "$j" | jq '.queued + .running')" = 0 ] && break
    sleep 0.1; i=$((i + 1))
done
echo "    jobs: $j"
# 4 positions x (6 alpha + 6 pca + 3 envmatte: only the plan's envmatte cameras have sweeps)
[ "$(echo "$j" | jq '.done')" = 60 ] && [ "$(echo "$j" | jq '.failed')" = 0 ] && ok fit_jobs_ran || fail fit_jobs_ran "$j"
a=$(python3 - "$S/jobs.journal" <<'PY'
import json, struct, sys
data, off, n, good = open(sys.argv[1], 'rb').read(), 0, 0, 0
while off + 24 <= len(data):
    magic, ln, seq, typ = struct.unpack_from('<4sIQH', data, off)
    r = json.loads(data[off + 20:off + 20 + ln]); off += 24 + ln
    if r['stage'] == 'alpha':
        n += 1; good += bool(r['ok'])
print(n, good)
PY
)
[ "$a" = "24 24" ] && ok every_alpha_fit_succeeds || fail every_alpha_fit_succeeds "alpha jobs, succeeded: $a"
# the last alpha fit starts the scan's opacity hull (model/hull.bin, written
# through a .tmp): wait for its end before looking for temp files
l=$(vt_wait_hull demo4)
[ -s "$S/model/hull.bin" ] && echo "$l" | grep -q "points from 24 viewpoints" && ok hull_built ||
    fail hull_built "$l"
[ -z "$(find "$S" -name '*.tmp')" ] && ok no_temp_files || fail no_temp_files
# every file the captures.json files name exists
missing=0
for cs in $(find "$S/captures" -name captures.json); do
    d=$(dirname "$cs")
    for f in $(jq -r '.images[].file' "$cs"); do [ -f "$d/$f" ] || missing=$((missing + 1)); done
done
[ $missing -eq 0 ] && ok captures_json_files_exist || fail captures_json_files_exist "$missing missing"
# and the references they name: 3 backdrops x 24 viewpoints, hard links to the calibration's
n_ref=0 missing=0
for cs in $(find "$S/captures" -name captures.json); do
    d=$(dirname "$cs")
    for f in $(jq -r '.images[] | .reference // empty' "$cs"); do
        n_ref=$((n_ref + 1))
        [ -f "$d/$f" ] && [ "$(stat -c %h "$d/$f")" -ge 2 ] || missing=$((missing + 1))
    done
done
[ $n_ref -eq 144 ] && [ $missing -eq 0 ] && ok references_linked || fail references_linked "$n_ref named, $missing missing"
# every viewpoint loads and fits its alpha matte (scanfit: the pool's code)
[ -x "$BIN/scanfit" ] || cp "$PWD/$BUILD/bin/scanfit" "$BIN/scanfit"
"$BIN/scanfit" alpha "$S/captures/p002/c3" --out "$W/fit-p002-c3" > "$W/fit.out" 2>&1 &&
    [ -f "$W/fit-p002-c3/alpha.exr" ] && ok viewpoint_alpha_fits || fail viewpoint_alpha_fits "$(tail -2 "$W/fit.out")"
# tiled half RGB, readable by OpenEXR's own tool
h=$(exrheader "$S/captures/p002/c4/sweep-v-002.exr" 2>&1)
echo "$h" | grep -q "16-bit floating-point" && echo "$h" | grep -q "tiledimage" &&
    ok exr_tiled_half || fail exr_tiled_half
# the HDR merge's saturation flags ride along as a half channel "flags" (daemon/spool.h)
echo "$h" | grep -q "flags, 16-bit floating-point" && ok capture_has_flags_channel ||
    fail capture_has_flags_channel "$(echo "$h" | grep -A5 channels)"
[ "$(status_field state)" = done ] && ok state_done || fail state_done

# radiance against the simulator's truth for that rig state (HDR sweep, single-exposure backdrop)
"$BIN/scansim" render --scene beer --size "$SIZE" --spp 4 --spp-edge 4 --cache "$W/cache" \
    --camera 0 --turntable-deg 90 --pattern "sweep:dir=1,0:offset=420:sigma=16" \
    --out "$W/truth-sweep.exr" >/dev/null 2>&1
p=$("$BIN/scansim" compare "$S/captures/p001/c0/sweep-h-010.exr" "$W/truth-sweep.exr" | sed -n 's/.*psnr_db \([0-9.]*\).*/\1/p')
echo "    HDR sweep capture vs truth: PSNR $p dB"
[ -n "$p" ] && [ "$(echo "$p > 35" | bc)" = 1 ] && ok hdr_radiance_matches_truth || fail hdr_radiance_matches_truth "psnr $p"
bd="sinusoid:wavelength=61:dir=0.6,0.8:phase=1.0472:c0=0,0,0:c1=1,1,1"
"$BIN/scansim" render --scene beer --size "$SIZE" --spp 4 --spp-edge 4 --cache "$W/cache" \
    --camera 0 --turntable-deg 90 --pattern "$bd" --pattern-bottom "$bd" \
    --out "$W/truth-bd.exr" >/dev/null 2>&1
p=$("$BIN/scansim" compare "$S/captures/p001/c0/backdrop-1.exr" "$W/truth-bd.exr" | sed -n 's/.*psnr_db \([0-9.]*\).*/\1/p')
echo "    single-exposure backdrop capture vs truth: PSNR $p dB"
[ -n "$p" ] && [ "$(echo "$p > 30" | bc)" = 1 ] && ok backdrop_radiance_matches_truth || fail backdrop_radiance_matches_truth "psnr $p"

# the journal replays: a restarted daemon sees the scan as done and starts nothing
vt_daemon_stop
vt_daemon_start
st=$(ctl list --json | jq -r '.scans[] | select(.plan == "demo4") | .state')
[ "$st" = done ] && ok journal_says_done || fail journal_says_done "$st"
[ "$(status_field state)" = idle ] && ok no_resume_of_done_scan || fail no_resume_of_done_scan
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
