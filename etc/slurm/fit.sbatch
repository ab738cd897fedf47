#!/bin/sh
# fit.sbatch — a spool's fitting jobs as Slurm job arrays (issue 18; the jobs
# are `scanfit jobs SPOOL`, workers/joblist.h). Run it as a plain script on a
# login node; it submits itself:
#
#   sh etc/slurm/fit.sbatch SPOOL [--max-running K (8)] [--partition P] [--account A]
#        [--time T (30:00 a task)] [--cpus N (1 a task)] [--bin DIR] [--after JOBID]
#
#   1. an array of the alpha jobs (phase 0), --array=0-N%K, one task a job;
#   2. an array of the stages that read their results (phase 1: envmatte, pca),
#      after the first array (afterany: a dependent job whose alpha failed
#      fails too, named, as in the local pool);
#   3. the hull, after the alpha array (it needs every silhouette), when the
#      scan is done and has none;
#   4. the job that marks the model complete (SPOOL/model/complete.json), after
#      all of them.
# The lists are snapshots in SPOOL/slurm/<stamp>-phaseP.list; each task writes
# its log to SPOOL/slurm/logs/<job name>-<array job>_<task>.log (the hull's and
# complete's: <job name>-<job>.log). Every task is
# `scanfit run SPOOL JOB` (idempotent, under the job's lock: a task run twice,
# or a job also run by another array or scannerd, is done once) and appends
# its result to SPOOL/jobs.journal, so `scanctl list` shows the spool's job
# counts as it does the local pool's. Prints one line:
#   alpha=ID after=ID hull=ID complete=ID      (ID "-" for an empty step)
# The spool and DIR (default: the folder of the scanfit in PATH) must be on a
# filesystem every node mounts at the same path.
#SBATCH --job-name=vt-fit
#SBATCH --cpus-per-task=1
set -eu
role=${VT_FIT_ROLE:-submit}

case $role in
task) # one array task: line SLURM_ARRAY_TASK_ID (from 0) of its list
    line=$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" "$VT_FIT_LIST")
    if [ -z "$line" ]; then
        echo "fit.sbatch: task $SLURM_ARRAY_TASK_ID: no such line in $VT_FIT_LIST" >&2
        exit 1
    fi
    echo "fit.sbatch: ${SLURM_ARRAY_JOB_ID}_$SLURM_ARRAY_TASK_ID on $(hostname): $line"
    # shellcheck disable=SC2086 # the job's words
    exec "$VT_BIN/scanfit" run "$VT_SPOOL" $line --threads "${SLURM_CPUS_PER_TASK:-1}"
    ;;
hull)
    exec "$VT_BIN/scanfit" run "$VT_SPOOL" hull --threads "${SLURM_CPUS_PER_TASK:-1}"
    ;;
complete)
    exec "$VT_BIN/scanfit" complete "$VT_SPOOL"
    ;;
submit) ;;
*)
    echo "fit.sbatch: VT_FIT_ROLE=$role: task, hull, complete or unset" >&2
    exit 2
    ;;
esac

usage() {
    echo "usage: sh etc/slurm/fit.sbatch SPOOL [--max-running K] [--partition P] [--account A]" >&2
    echo "       [--time T] [--cpus N] [--bin DIR] [--after JOBID]" >&2
    exit 2
}
[ $# -ge 1 ] || usage
spool=$1; shift
max=8 part="" acct="" tlim=30:00 cpus=1 bin="" after=""
while [ $# -gt 0 ]; do
    [ $# -ge 2 ] || usage
    case $1 in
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
case $max in ''|*[!0-9]*|0) echo "fit.sbatch: --max-running $max: a whole number >= 1" >&2; exit 2 ;; esac
case $cpus in ''|*[!0-9]*|0) echo "fit.sbatch: --cpus $cpus: a whole number >= 1" >&2; exit 2 ;; esac
[ -d "$spool" ] || { echo "fit.sbatch: $spool: not a folder" >&2; exit 1; }
spool=$(cd "$spool" && pwd -P)
if [ -z "$bin" ]; then
    s=$(command -v scanfit) || { echo "fit.sbatch: no scanfit in PATH (--bin DIR)" >&2; exit 1; }
    bin=$(dirname "$s")
fi
bin=$(cd "$bin" && pwd -P)
[ -x "$bin/scanfit" ] || { echo "fit.sbatch: $bin/scanfit is missing" >&2; exit 1; }
self=$(cd "$(dirname "$0")" && pwd -P)/$(basename "$0")

dir=$spool/slurm
mkdir -p "$dir/logs"
stamp=$(date -u +%Y%m%dT%H%M%S)-$$
common="--parsable --cpus-per-task=$cpus --time=$tlim"
[ -n "$part" ] && common="$common --partition=$part"
[ -n "$acct" ] && common="$common --account=$acct"

# sub NAME DEPENDENCY [sbatch options]: submit this script; prints the job id
sub() {
    name=$1 dep=$2; shift 2
    d=""
    [ -n "$dep" ] && d="--dependency=afterany:$dep"
    # shellcheck disable=SC2086
    id=$(VT_SPOOL=$spool VT_BIN=$bin sbatch $common $d --job-name="$name" "$@" "$self") || return 1
    echo "${id%%;*}"
}

ids=""
a="-" b="-" h="-" c="-"
for ph in 0 1; do
    list=$dir/$stamp-phase$ph.list
    "$bin/scanfit" jobs "$spool" --phase $ph > "$list"
    n=$(wc -l < "$list")
    [ "$n" -gt 0 ] || continue
    dep=$after
    [ $ph = 1 ] && [ "$a" != - ] && dep=$a
    id=$(VT_FIT_ROLE=task VT_FIT_LIST=$list sub "vt-fit$ph" "$dep" --array="0-$((n - 1))%$max" \
        --output="$dir/logs/%x-%A_%a.log") ||
        { echo "fit.sbatch: sbatch of phase $ph failed" >&2; exit 1; }
    if [ $ph = 0 ]; then a=$id; else b=$id; fi
    ids="$ids${ids:+:}$id"
done
if [ -n "$("$bin/scanfit" jobs "$spool" --phase 2)" ]; then
    dep=$after
    [ "$a" != - ] && dep=$a
    h=$(VT_FIT_ROLE=hull sub vt-hull "$dep" --output="$dir/logs/%x-%j.log") || { echo "fit.sbatch: sbatch of the hull failed" >&2; exit 1; }
    ids="$ids${ids:+:}$h"
fi
[ -z "$ids" ] && ids=$after
c=$(VT_FIT_ROLE=complete sub vt-complete "$ids" --output="$dir/logs/%x-%j.log") || { echo "fit.sbatch: sbatch of complete failed" >&2; exit 1; }
echo "alpha=$a after=$b hull=$h complete=$c"
