#!/bin/sh
# sup_fit — a capture set fitted through the worker pool (daemon/supervisor.h, via
# build/bin/scanpool: fork server, forked workers, socketpairs, job messages)
# gives the same files as `scanfit <stage>` on the same folder, byte for byte
# (EXR files and pca.bin; envmatte.json apart from its timings). Two
# viewpoints run in parallel on two workers; a damaged capture set fails its
# jobs with the input named while the other viewpoint's jobs complete; every
# result is journaled. One ok/FAIL/skip line per check.
set -u
BUILD=${BUILD:-build}
PY=/usr/bin/python3
failed=0
ok() { echo "ok sup_fit/$1"; }
bad() { echo "FAIL sup_fit/$1: $2"; failed=1; }

dir=$(mktemp -d "${TMPDIR:-/tmp}/vt-pool-fit-XXXXXX") || exit 1
trap 'rm -rf "$dir"' EXIT INT TERM
for b in scansim scanfit scanpool; do
    if [ ! -x "$BUILD/bin/$b" ]; then
        bad binaries "$BUILD/bin/$b is missing (run make)"
        exit 1
    fi
done

# numbers on the command line (issue 17): strict and in range, usage (exit 2) naming the option
for a in "--workers -1" "--workers 1e9" "--threads nan" "--job-timeout-ms 5s"; do
    "$BUILD/bin/scanpool" $a "$dir/none" --out "$dir/none-fit" >"$dir/usage.log" 2>&1
    st=$?
    if [ $st -eq 2 ] && grep -qF -- "scanpool: $a:" "$dir/usage.log"; then
        ok "usage_$(echo "$a" | tr -c 'a-z0-9\n' _)"
    else
        bad "usage_$(echo "$a" | tr -c 'a-z0-9\n' _)" "exit $st: $(head -n 1 "$dir/usage.log")"
    fi
done

cs=$dir/cs
if ! "$BUILD/bin/scansim" capture-set --scene glass-sphere --camera 0 \
        --plan etc/plans/demo.json --size 64x48 --out "$cs" >"$dir/sim.log" 2>&1; then
    bad capture_set "scansim capture-set failed: $(tail -n 1 "$dir/sim.log")"
    exit 1
fi
ok capture_set

for st in alpha envmatte pca; do
    if ! "$BUILD/bin/scanfit" $st "$cs" --out "$dir/ref" >>"$dir/scanfit.log" 2>&1; then
        bad scanfit "scanfit $st failed: $(tail -n 1 "$dir/scanfit.log")"
        exit 1
    fi
done
ok scanfit

# two viewpoints (the same set into two fit folders) on two workers
if "$BUILD/bin/scanpool" --workers 2 --journal "$dir/jobs.journal" \
        "$cs" --out "$dir/pool1" "$cs" --out "$dir/pool2" >"$dir/pool.log" 2>"$dir/pool.err"; then
    ok sup_run
else
    bad sup_run "scanpool failed: $(tail -n 3 "$dir/pool.log" "$dir/pool.err")"
fi
n=$(grep -c '^done ' "$dir/pool.log")
if [ "$n" = 6 ]; then ok sup_jobs_done; else bad sup_jobs_done "$n of 6 jobs done"; fi

same=1
for v in pool1 pool2; do
    for f in alpha.exr fg.exr envmatte.exr pca.bin; do
        if ! cmp -s "$dir/ref/$f" "$dir/$v/$f"; then
            same=0
            bad "identical_$f" "$v/$f differs from scanfit's (or is missing)"
        fi
    done
done
[ $same = 1 ] && ok identical_files

if "$PY" - "$dir/ref/envmatte.json" "$dir/pool1/envmatte.json" <<'EOF'
import json, sys
def strip(o):
    if isinstance(o, dict):
        return {k: strip(v) for k, v in o.items() if 'seconds' not in k}
    if isinstance(o, list):
        return [strip(v) for v in o]
    return o
a, b = (strip(json.load(open(p))) for p in sys.argv[1:3])
# threads differ (scanfit: all cores; a pool job: cores / workers); not a result
for d in (a, b):
    if isinstance(d.get('options'), dict):
        d['options'].pop('threads', None)
sys.exit(0 if a == b else 1)
EOF
then ok envmatte_json; else bad envmatte_json "envmatte.json differs beyond timings"; fi

# a damaged set fails with its folder named; the good viewpoint still completes
mkdir -p "$dir/broken"
"$BUILD/bin/scanpool" --workers 2 "$dir/broken" --out "$dir/pool3" "$cs" --out "$dir/pool4" \
    >"$dir/pool2.log" 2>/dev/null
rc=$?
nf=$(grep -c '^failed .*broken' "$dir/pool2.log")
nd=$(grep -c '^done ' "$dir/pool2.log")
if [ $rc = 1 ] && [ "$nf" = 3 ] && [ "$nd" = 3 ] && cmp -s "$dir/ref/envmatte.exr" "$dir/pool4/envmatte.exr"; then
    ok damaged_set
else
    bad damaged_set "rc $rc, $nf failed naming the folder, $nd done: $(head -n 3 "$dir/pool2.log")"
fi

# six JR_JOB_DONE records in the journal (daemon/journal.h framing)
if "$PY" - "$dir/jobs.journal" <<'EOF'
import json, struct, sys
data = open(sys.argv[1], 'rb').read()
off, n = 0, 0
while off + 24 <= len(data):
    magic, ln, seq, typ = struct.unpack_from('<4sIQH', data, off)
    assert magic == b'VTJR' and typ == 5
    rec = json.loads(data[off + 20:off + 20 + ln])
    assert rec['ok'] and rec['attempts'] == 1 and rec['stage'] in ('alpha', 'envmatte', 'pca')
    off += 20 + ln + 4
    n += 1
sys.exit(0 if n == 6 and off == len(data) else 1)
EOF
then ok journal; else bad journal "jobs.journal does not hold 6 valid job records"; fi

exit $failed
