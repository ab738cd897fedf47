#!/bin/sh
# Run a command inside a private user + network namespace with lo up and
# 127.0.0.2-127.0.0.7 added (DESIGN §8): six fake GigE cameras each need
# their own address, and the host's network is never touched.
#   sh tests/sim/netns.sh COMMAND [ARGS...]
# Sets VT_NETNS=1 inside. Exits 77 when user namespaces are unavailable
# (callers print "skip"). Extra addresses: VT_NETNS_ADDRS="127.0.0.8 ...".
set -eu
if [ "${VT_NETNS:-}" = 1 ]; then
    exec "$@"
fi
if ! unshare --user --map-root-user --net true 2>/dev/null; then
    echo "netns.sh: unshare --user --map-root-user --net is not permitted here" >&2
    exit 77
fi
exec unshare --user --map-root-user --net sh -c '
    set -e
    ip link set lo up
    for a in 127.0.0.2 127.0.0.3 127.0.0.4 127.0.0.5 127.0.0.6 127.0.0.7 ${VT_NETNS_ADDRS:-}; do
        ip addr add "$a/8" dev lo
    done
    VT_NETNS=1 exec "$@"' netns "$@"
