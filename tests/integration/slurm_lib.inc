# Shared by the Slurm tests and benchmarks (sourced): a real single-node Slurm
# cluster on this machine, private to the caller (issue 18). munged, slurmctld
# and slurmd run as root in the foreground (-F / -D) from a generated
# slurm.conf in $SL (a temp dir): private state, spool, munge key and socket,
# loopback addresses, ports picked free for this run. Every wait is bounded;
# sl_stop kills only the pids sl_start started.
#
#   sl_need            exit 0 with "skip ..." when not root or the packages are missing
#   sl_start DIR CPUS  the cluster in DIR with CPUS cpus on its one node; exports
#                      SLURM_CONF (every sbatch/squeue/scontrol of the caller uses it)
#   sl_stop            stop slurmd, slurmctld, munged (bounded waits, then SIGKILL)
SL_PIDS=

sl_need() {
    if [ "$(id -u)" != 0 ]; then
        echo "skip $T_NAME/all: the Slurm test runs munged, slurmctld and slurmd as root (uid $(id -u))"
        exit 0
    fi
    for p in munged slurmctld slurmd sbatch squeue scontrol; do
        if ! command -v "$p" >/dev/null 2>&1 && [ ! -x "/usr/sbin/$p" ]; then
            echo "skip $T_NAME/all: $p is missing (Debian packages slurm-wlm and munge, etc/debian-packages)"
            exit 0
        fi
    done
}

# A TCP port free on 127.0.0.1 now (the kernel's pick).
sl_free_port() {
    python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

sl_start() {
    SL=$1 cpus=${2:-2}
    mkdir -p "$SL/state" "$SL/spool" "$SL/munge" "$SL/log"
    chmod 700 "$SL/munge"
    dd if=/dev/urandom of="$SL/munge/munge.key" bs=1024 count=1 2>/dev/null
    chmod 400 "$SL/munge/munge.key"
    host=$(hostname -s)
    cport=$(sl_free_port) dport=$(sl_free_port)
    mem=$(awk '/MemTotal/ {print int($2 / 1024 / 2)}' /proc/meminfo)
    cat > "$SL/slurm.conf" <<EOC
ClusterName=vitrine-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$cport
SlurmdPort=$dport
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SL/munge/munge.socket
StateSaveLocation=$SL/state
SlurmdSpoolDir=$SL/spool/slurmd-%n
SlurmctldPidFile=$SL/slurmctld.pid
SlurmdPidFile=$SL/slurmd.pid
SlurmctldLogFile=$SL/log/slurmctld.log
SlurmdLogFile=$SL/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MinJobAge=600
MaxArraySize=10001
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
SchedulerParameters=defer_batch=0,sched_min_interval=0,batch_sched_delay=0
NodeName=vtnode NodeHostname=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=vt Nodes=vtnode Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOC
    export SLURM_CONF=$SL/slurm.conf
    munged -F --force --key-file="$SL/munge/munge.key" --socket="$SL/munge/munge.socket" \
        --pid-file="$SL/munge/munged.pid" --log-file="$SL/log/munged.log" \
        --seed-file="$SL/munge/munge.seed" > "$SL/log/munged.out" 2>&1 &
    SL_PIDS="$!"
    i=0
    while [ ! -S "$SL/munge/munge.socket" ] && [ $i -lt 100 ]; do sleep 0.05; i=$((i + 1)); done
    [ -S "$SL/munge/munge.socket" ] || { echo "munged did not start: $(tail -n 3 "$SL/log/munged.log" "$SL/log/munged.out")"; return 1; }
    slurmctld -D -i -f "$SL/slurm.conf" > "$SL/log/slurmctld.out" 2>&1 &
    SL_PIDS="$! $SL_PIDS"
    slurmd -D -N vtnode -f "$SL/slurm.conf" > "$SL/log/slurmd.out" 2>&1 &
    SL_PIDS="$! $SL_PIDS"
    # ready: the node is idle in the partition (bounded: 60 s in all, 5 s a call)
    end=$(($(date +%s) + 60)) st=""
    while [ "$(date +%s)" -lt $end ]; do
        for p in $SL_PIDS; do
            kill -0 "$p" 2>/dev/null || { echo "a Slurm daemon (pid $p) exited: $(tail -n 3 "$SL"/log/*.out "$SL"/log/*.log 2>/dev/null)"; return 1; }
        done
        st=$(timeout 5 sinfo -h -n vtnode -o %t 2>/dev/null)
        case "$st" in idle*|mix*|alloc*|drain*) return 0 ;; esac
        sleep 0.2
    done
    echo "the Slurm node did not come up (state '$st'): $(tail -n 3 "$SL/log/slurmctld.log" "$SL/log/slurmd.log" 2>/dev/null)"
    return 1
}

sl_stop() {
    for p in $SL_PIDS; do kill "$p" 2>/dev/null; done
    for p in $SL_PIDS; do
        i=0
        while kill -0 "$p" 2>/dev/null && [ $i -lt 100 ]; do sleep 0.05; i=$((i + 1)); done
        kill -9 "$p" 2>/dev/null
        wait "$p" 2>/dev/null
    done
    SL_PIDS=
}

# sl_wait_jobs TIMEOUT_S JOBID...: until none of them is in squeue (bounded).
sl_wait_jobs() {
    limit=$1; shift
    ids=$(echo "$@" | tr ' ' ',')
    end=$(($(date +%s) + limit))
    while [ "$(date +%s)" -lt $end ]; do
        q=$(timeout 10 squeue -h -j "$ids" -o %i 2>/dev/null) && [ -z "$q" ] && return 0
        sleep 0.2
    done
    return 1
}

# Re-run the calling script as real root in a private network namespace (lo
# up, 127.0.0.2-7 added as tests/sim/netns.sh does), without a user
# namespace: slurmctld and slurmd drop supplementary groups, which a user
# namespace forbids. Sets VT_NETNS=1 inside, so daemon_lib.inc stays there.
sl_enter_netns() {
    [ "${VT_NETNS:-}" = 1 ] && return 0
    if ! unshare --net true 2>/dev/null; then
        echo "skip $T_NAME/all: unshare --net is not permitted here"
        exit 0
    fi
    exec unshare --net sh -c '
        set -e
        ip link set lo up
        for a in 127.0.0.2 127.0.0.3 127.0.0.4 127.0.0.5 127.0.0.6 127.0.0.7; do
            ip addr add "$a/8" dev lo
        done
        VT_NETNS=1 exec "$@"' netns sh "$0" "$@"
}
