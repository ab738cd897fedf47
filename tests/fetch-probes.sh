#!/bin/sh
# Fetch the CC0 HDR light probes of npm @pmndrs/assets into .cache/probes/ (not in git).
#
# The package's hdri/NAME.exr.js files are ES modules of one line,
#   export default 'data:application/exr;base64,<base64 of an OpenEXR file>'
# (version 1.7.0: 18 probes, each 512x256 half RGB, DWAB compression). This
# script packs the package with npm into .cache/npm/, decodes every
# hdri/*.exr.js into .cache/probes/NAME.exr and checks the EXR magic number.
# Idempotent: does nothing when every probe is already there. Exits non-zero,
# saying why on its last line, when npm or the registry cannot be reached.
# Called by `make probes` and, when the probes are absent, by test_exrio.
set -u
PKG=@pmndrs/assets
VER=1.7.0
cd "$(dirname "$0")/.." || exit 1
npmdir=.cache/npm
out=.cache/probes
tgz=$npmdir/pmndrs-assets-$VER.tgz

die() { echo "fetch-probes: $*" >&2; echo "fetch-probes: $*"; exit 1; }

if [ -f "$out/.complete" ]; then
    n=$(ls "$out"/*.exr 2>/dev/null | wc -l)
    if [ "$n" -gt 0 ] && [ "$n" -eq "$(cat "$out/.complete")" ]; then
        echo "fetch-probes: $n probes already in $out, nothing to do"
        exit 0
    fi
fi
mkdir -p "$npmdir" "$out" || die "cannot create $npmdir or $out"
# one fetch at a time (the plain and the sanitizer test runs may start it together)
if command -v flock >/dev/null 2>&1; then
    exec 9>"$npmdir/.lock"
    flock -w 600 9 || die "timed out waiting for another fetch-probes.sh"
    if [ -f "$out/.complete" ] && [ "$(ls "$out"/*.exr 2>/dev/null | wc -l)" -eq "$(cat "$out/.complete")" ]; then
        echo "fetch-probes: probes already in $out (fetched by another run)"
        exit 0
    fi
fi
if [ ! -s "$tgz" ]; then
    command -v npm >/dev/null 2>&1 || die "npm unreachable: npm is not installed (not on PATH)"
    echo "fetch-probes: npm pack $PKG@$VER into $npmdir"
    if ! timeout 300 npm pack "$PKG@$VER" --pack-destination "$npmdir" \
        --cache "$npmdir/cache" --fetch-retries=1 --fetch-timeout=60000 \
        --loglevel=error >"$npmdir/pack.log" 2>&1; then
        tail -n 5 "$npmdir/pack.log" >&2
        rm -f "$tgz"
        why=$(grep -m1 'FetchError\|E404\|ETIMEDOUT\|EAI_AGAIN\|ENOTFOUND' "$npmdir/pack.log" ||
              head -n 1 "$npmdir/pack.log")
        die "npm unreachable: npm pack $PKG@$VER failed: $(echo "$why" | sed 's/^npm error //')"
    fi
    [ -s "$tgz" ] || die "npm pack did not produce $tgz"
fi
ext=$npmdir/extract
rm -rf "$ext" && mkdir -p "$ext" || die "cannot create $ext"
tar -xzf "$tgz" -C "$ext" package/hdri 2>/dev/null || die "$tgz has no package/hdri folder"
count=0
for js in "$ext"/package/hdri/*.exr.js; do
    [ -f "$js" ] || continue
    name=$(basename "$js" .exr.js)
    dst=$out/$name.exr
    if [ ! -s "$dst" ]; then
        head -c 60 "$js" | grep -q "^export default 'data:application/exr;base64," ||
            die "$js: not an 'export default data:application/exr;base64,' module"
        sed -e "s/^export default 'data:application\/exr;base64,//" -e "s/'[; ]*\$//" "$js" |
            tr -d '\n\r ' | base64 -d >"$dst.tmp" 2>/dev/null || die "$js: bad base64"
        magic=$(od -An -tx1 -N4 "$dst.tmp" | tr -d ' \n')
        [ "$magic" = 762f3101 ] || die "$js: decoded data is not OpenEXR (magic $magic)"
        mv "$dst.tmp" "$dst" || die "cannot write $dst"
        echo "fetch-probes: decoded $name.exr ($(wc -c <"$dst") bytes)"
    fi
    count=$((count + 1))
done
rm -rf "$ext"
[ "$count" -gt 0 ] || die "$tgz holds no hdri/*.exr.js"
echo "$count" >"$out/.complete"
echo "fetch-probes: $count probes in $out"
