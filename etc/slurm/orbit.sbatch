#!/bin/sh
# orbit.sbatch — an orbit animation of a spool's model as a Slurm job array,
# one frame a task (`scanrender orbit ... --frame K`, issue 18). Run it as a
# plain script; it submits itself:
#
#   sh etc/slurm/orbit.sbatch SPOOL --envmap E.exr --frames N --out DIR
#        [--max-running K (8)] [--partition P] [--account A] [--time T (30:00)]
#        [--cpus N (1)] [--bin DIR] [--after JOBID] [-- scanrender orbit options]
#
# e.g. --after the complete job fit.sbatch printed. Frame K is DIR/frame-KKKK.png,
# the same file and camera as `scanrender orbit` of the whole orbit; each task's
# log is DIR/logs/vt-orbit-<array job>_<task>.log. Prints the array's job id.
# Options after "--" go to every `scanrender orbit` (no spaces inside one).
#SBATCH --job-name=vt-orbit
#SBATCH --cpus-per-task=1
set -eu
if [ "${VT_ORBIT_ROLE:-submit}" = task ]; then
    echo "orbit.sbatch: ${SLURM_ARRAY_JOB_ID}_$SLURM_ARRAY_TASK_ID on $(hostname): frame $SLURM_ARRAY_TASK_ID"
    # shellcheck disable=SC2086 # the options' words
    exec "$VT_BIN/scanrender" orbit "$VT_SPOOL" --envmap "$VT_ENVMAP" --frames "$VT_FRAMES" \
        --out "$VT_OUT" --frame "$SLURM_ARRAY_TASK_ID" --threads "${SLURM_CPUS_PER_TASK:-1}" $VT_ORBIT_ARGS
fi

usage() {
    echo "usage: sh etc/slurm/orbit.sbatch SPOOL --envmap E.exr --frames N --out DIR [--max-running K]" >&2
    echo "       [--partition P] [--account A] [--time T] [--cpus N] [--bin DIR] [--after JOBID] [-- OPTIONS]" >&2
    exit 2
}
[ $# -ge 1 ] || usage
spool=$1; shift
max=8 part="" acct="" tlim=30:00 cpus=1 bin="" after="" env="" frames="" out="" extra=""
while [ $# -gt 0 ]; do
    if [ "$1" = -- ]; then shift; extra="$*"; break; fi
    [ $# -ge 2 ] || usage
    case $1 in
    --envmap) env=$2 ;;
    --frames) frames=$2 ;;
    --out) out=$2 ;;
    --max-running) max=$2 ;;
    --partition) part=$2 ;;
    --account) acct=$2 ;;
    --time) tlim=$2 ;;
    --cpus) cpus=$2 ;;
    --bin) bin=$2 ;;
    --after) after=$2 ;;
    *) usage ;;
    esac
    shift 2
done
[ -n "$env" ] && [ -n "$frames" ] && [ -n "$out" ] || usage
case $frames in ''|*[!0-9]*|0) echo "orbit.sbatch: --frames $frames: a whole number >= 1" >&2; exit 2 ;; esac
case $max in ''|*[!0-9]*|0) echo "orbit.sbatch: --max-running $max: a whole number >= 1" >&2; exit 2 ;; esac
[ -d "$spool" ] || { echo "orbit.sbatch: $spool: not a folder" >&2; exit 1; }
[ -f "$env" ] || { echo "orbit.sbatch: $env: no such environment map" >&2; exit 1; }
if [ -z "$bin" ]; then
    s=$(command -v scanrender) || { echo "orbit.sbatch: no scanrender in PATH (--bin DIR)" >&2; exit 1; }
    bin=$(dirname "$s")
fi
mkdir -p "$out/logs"
spool=$(cd "$spool" && pwd -P) bin=$(cd "$bin" && pwd -P) out=$(cd "$out" && pwd -P)
env=$(cd "$(dirname "$env")" && pwd -P)/$(basename "$env")
self=$(cd "$(dirname "$0")" && pwd -P)/$(basename "$0")
set -- --parsable --array="0-$((frames - 1))%$max" --cpus-per-task="$cpus" --time="$tlim" \
    --job-name=vt-orbit --output="$out/logs/%x-%A_%a.log"
[ -n "$part" ] && set -- "$@" --partition="$part"
[ -n "$acct" ] && set -- "$@" --account="$acct"
[ -n "$after" ] && set -- "$@" --dependency=afterok:"$after"
id=$(VT_ORBIT_ROLE=task VT_SPOOL=$spool VT_BIN=$bin VT_ENVMAP=$env VT_FRAMES=$frames VT_OUT=$out \
    VT_ORBIT_ARGS=$extra sbatch "$@" "$self") || { echo "orbit.sbatch: sbatch failed" >&2; exit 1; }
echo "${id%%;*}"
