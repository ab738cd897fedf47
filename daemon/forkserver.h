/*
 * forkserver — the worker pool's fork server (daemon/supervisor.h): a child forked
 * by sup_create while scannerd is still single-threaded, which forks every
 * worker (replacements included) so that no worker inherits the daemon's
 * threads, libusb or Aravis sessions. The daemon and the server speak fixed
 * size messages on a SOCK_SEQPACKET socketpair; a new worker's socket comes
 * back in SCM_RIGHTS. Workers run workers/job.h's job_serve on fd 3, niced,
 * SCHED_BATCH, killed with the server (PR_SET_PDEATHSIG).
 */
#ifndef VT_FORKSERVER_H
#define VT_FORKSERVER_H

#include <stddef.h>
#include <stdint.h>

enum fs_op {
	FS_SPAWN = 1,           /* daemon -> server: start a worker in slot */
	FS_KILL = 2,            /* daemon -> server: SIGKILL slot's worker (if still alive) */
	FS_SPAWNED = 3,         /* server -> daemon: slot's worker pid, its socket in SCM_RIGHTS */
	FS_EXITED = 4,          /* server -> daemon: slot's worker pid was reaped, wait status */
	FS_SPAWN_FAILED = 5,    /* server -> daemon: errno in status */
};

struct fs_msg {
	uint32_t op;
	uint32_t slot;
	int32_t pid;
	int32_t status;
};

/* Send m on fd (with pass_fd in SCM_RIGHTS if >= 0): 0, or -errno. */
int fsrv_send(int fd, const struct fs_msg *m, int pass_fd);
/* A wait status in words: "killed by SIGSEGV (Segmentation fault)", "exited with status 3". */
void fsrv_describe_status(int st, char *buf, size_t size);
/* The server's loop on ctl (in the forked child): never returns. */
_Noreturn void fsrv_main(int ctl, int worker_nice);

#endif
