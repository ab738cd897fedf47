#!/bin/sh
# make checksymbols: every exported symbol of a module carries one prefix
# (STYLE.md). Lists, per object file of the library, the prefixes its global
# symbols use when there is more than one; exits 1 if any module mixes them.
# g_poll is exempt: tests/sim/sim_camera.c interposes GLib's own function by
# name for the fake cameras' threads (it must keep GLib's name).
set -u
lib=${1:-build/libvitrine.a}
status=0
nm -g --defined-only "$lib" | awk '
    /:$/ { obj = $1; sub(":$", "", obj); next }
    NF == 3 && $2 ~ /[TDBR]/ && $3 !~ /^_Z/ && $3 != "g_poll" {
        p = $3; i = index(p, "_"); if (i > 0) p = substr(p, 1, i); prefixes[obj] = prefixes[obj] " " p
    }
    END {
        bad = 0
        for (o in prefixes) {
            n = split(prefixes[o], a, " "); delete seen; k = 0; list = ""
            for (j = 1; j <= n; j++) if (!(a[j] in seen)) { seen[a[j]] = 1; k++; list = list " " a[j] }
            if (k > 1) { print o ":" list; bad = 1 }
        }
        exit bad
    }' || status=1
[ $status -eq 0 ] && echo "checksymbols: every module exports one prefix"
exit $status
