#!/bin/sh
# `make install` into a DESTDIR (issue 17, "installable and confined"): the
# programs (and not the simulator), config, plans, the unit with this
# install's paths, the sysusers.d / tmpfiles.d entries; `systemd-analyze
# verify` accepts the unit, its exposure score is at most 3.0, and
# systemd-sysusers reads the user entry.
T_NAME=install
BUILD=${BUILD:-build}
failures=0
ok() { echo "ok $T_NAME/$1"; }
fail() { echo "FAIL $T_NAME/$1${2:+: $2}"; failures=$((failures + 1)); }
W=$(mktemp -d "${TMPDIR:-/tmp}/vt-install-XXXXXX")
trap 'rm -rf "$W"' EXIT INT TERM
D=$W/root
make -s install BUILD="$BUILD" DESTDIR="$D" PREFIX=/usr > "$W/make.log" 2>&1 && ok make_install ||
    { fail make_install "$(tail -5 "$W/make.log")"; exit 1; }
missing=
for f in usr/bin/scannerd usr/bin/scanctl usr/bin/scanfit usr/bin/scanrender usr/bin/scanpool \
         etc/vitrine/scannerd.conf etc/vitrine/plans/demo.json usr/lib/systemd/system/scannerd.service \
         usr/lib/sysusers.d/vitrine.conf usr/lib/tmpfiles.d/vitrine.conf usr/share/doc/vitrine/README.md; do
    [ -e "$D/$f" ] || missing="$missing $f"
done
[ -z "$missing" ] && ok files_installed || fail files_installed "missing:$missing"
[ ! -e "$D/usr/bin/scansim" ] && [ ! -e "$D/usr/bin/simclient" ] && ok simulator_not_installed ||
    fail simulator_not_installed
U=$D/usr/lib/systemd/system/scannerd.service
grep -q '^ExecStart=/usr/bin/scannerd --config /etc/vitrine/scannerd.conf$' "$U" && ok unit_paths ||
    fail unit_paths "$(grep ExecStart "$U")"
# PREFIX reaches the unit
make -s install BUILD="$BUILD" DESTDIR="$W/root2" PREFIX=/opt/vt > "$W/make2.log" 2>&1 &&
    grep -q '^ExecStart=/opt/vt/bin/scannerd ' "$W/root2/opt/vt/lib/systemd/system/scannerd.service" &&
    ok prefix_in_unit || fail prefix_in_unit "$(tail -3 "$W/make2.log")"
if ! command -v systemd-analyze >/dev/null 2>&1; then
    echo "skip $T_NAME/systemd: systemd-analyze is not installed (Debian package systemd)"
    exit $([ $failures -eq 0 ] && echo 0 || echo 1)
fi
# verify the unit as installed, its ExecStart pointing into the DESTDIR
sed "s|^ExecStart=/usr/bin/|ExecStart=$D/usr/bin/|" "$U" > "$W/scannerd.service"
systemd-analyze verify --man=no --recursive-errors=no "$W/scannerd.service" > "$W/verify.log" 2>&1 &&
    [ ! -s "$W/verify.log" ] && ok unit_verifies || fail unit_verifies "$(cat "$W/verify.log")"
score=$(systemd-analyze security --offline=true "$W/scannerd.service" 2>/dev/null |
        sed -n 's/.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p')
echo "    systemd-analyze security scannerd.service: ${score:-?}"
[ -n "$score" ] && [ "$(echo "$score <= 3.0" | bc)" = 1 ] && ok exposure_at_most_3 ||
    fail exposure_at_most_3 "score ${score:-not printed}"
if systemd-sysusers --help 2>/dev/null | grep -q -- --dry-run; then
    systemd-sysusers --root="$D" --dry-run > "$W/sysusers.log" 2>&1 &&
        grep -q "Creating user 'vitrine'" "$W/sysusers.log" && ok sysusers_entry ||
        fail sysusers_entry "$(cat "$W/sysusers.log")"
fi
[ $failures -eq 0 ]
