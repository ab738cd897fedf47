#!/bin/sh
# Install the Debian packages of etc/debian-packages that are missing.
# As root: apt-get update + install. Otherwise: print the exact command and fail.
set -u
here=$(dirname "$0")
missing=""
for p in $(grep -v '^[[:space:]]*#' "$here/debian-packages" | grep -v '^[[:space:]]*$'); do
    st=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null)
    case "$st" in *"install ok installed"*) ;; *) missing="$missing $p" ;; esac
done
[ -z "$missing" ] && exit 0
cmd="apt-get install -y --no-install-recommends$missing"
if [ "$(id -u)" = 0 ]; then
    echo "vitrine: installing:$missing" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >&2 && $cmd >&2 && exit 0
    echo "vitrine: apt-get failed; run by hand: $cmd" >&2
    exit 1
fi
echo "vitrine: missing Debian packages:$missing" >&2
echo "vitrine: run as root:  apt-get update && $cmd" >&2
exit 1
