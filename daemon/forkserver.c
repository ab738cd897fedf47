#include "daemon/forkserver.h"

#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include "daemon/supervisor.h"
#include "workers/job.h"

int fsrv_send(int fd, const struct fs_msg *m, int pass_fd)
{
	struct iovec iov = {(void *)m, sizeof(*m)};
	union {
		char buf[CMSG_SPACE(sizeof(int))];
		struct cmsghdr align;
	} u;
	struct msghdr mh;
	ssize_t n;

	memset(&mh, 0, sizeof(mh));
	mh.msg_iov = &iov;
	mh.msg_iovlen = 1;
	if (pass_fd >= 0) {
		struct cmsghdr *c;
		memset(&u, 0, sizeof(u));
		mh.msg_control = u.buf;
		mh.msg_controllen = sizeof(u.buf);
		c = CMSG_FIRSTHDR(&mh);
		c->cmsg_level = SOL_SOCKET;
		c->cmsg_type = SCM_RIGHTS;
		c->cmsg_len = CMSG_LEN(sizeof(int));
		memcpy(CMSG_DATA(c), &pass_fd, sizeof(int));
	}
	do
		n = sendmsg(fd, &mh, MSG_NOSIGNAL);
	while (n < 0 && errno == EINTR);
	return n == (ssize_t)sizeof(*m) ? 0 : -(n < 0 ? errno : EIO);
}

/* In a new worker: keep only fd (and 0-2), default signals, below the daemon. */
static void worker_child(int fd, int nice_inc, pid_t server)
{
	sigset_t all;
	int devnull;

	sigemptyset(&all);
	sigprocmask(SIG_SETMASK, &all, NULL);
	prctl(PR_SET_PDEATHSIG, SIGKILL);
	if (getppid() != server)
		_exit(0);
	if (fd != 3) {
		if (dup2(fd, 3) < 0)
			_exit(1);
		fd = 3;
	}
	close_range(4, ~0u, 0);
	/* nothing may write to the daemon's stdout: stray prints go to the log */
	dup2(2, 1);
	devnull = open("/dev/null", O_RDONLY | O_CLOEXEC);
	if (devnull >= 0) {
		dup2(devnull, 0);
		close(devnull);
	}
	errno = 0;
	int cur = getpriority(PRIO_PROCESS, 0);
	if (!(cur == -1 && errno) && nice_inc > 0) {
		struct sched_param sp = {0};
		setpriority(PRIO_PROCESS, 0, cur + nice_inc > 19 ? 19 : cur + nice_inc);
		/* batch: a worker waking never preempts the sequencer */
		sched_setscheduler(0, SCHED_BATCH, &sp);
	}
	_exit(job_serve(fd) ? 1 : 0);
}

void fsrv_main(int ctl, int worker_nice)
{
	pid_t pid[SUP_MAX_WORKERS] = {0};
	pid_t self = getpid();
	struct sigaction sa;
	sigset_t chld;
	int sfd;

	prctl(PR_SET_PDEATHSIG, SIGKILL);
	if (ctl != 3) {
		if (dup2(ctl, 3) < 0)
			_exit(1);
		ctl = 3;
	}
	close_range(4, ~0u, 0);
	dup2(2, 1);
	memset(&sa, 0, sizeof(sa));
	sa.sa_handler = SIG_DFL;
	for (int s = 1; s < NSIG; s++)
		if (s != SIGKILL && s != SIGSTOP)
			sigaction(s, &sa, NULL);
	sa.sa_handler = SIG_IGN;
	sigaction(SIGPIPE, &sa, NULL);
	/* ^C on a terminal and systemd's SIGTERM to the whole cgroup are the daemon's to
	 * handle: it ends the workers (EOF, then SIGKILL from here); were they to die
	 * first, their jobs would be journaled as failed and not redone on resume */
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	sigaction(SIGHUP, &sa, NULL);
	sigemptyset(&chld);
	sigaddset(&chld, SIGCHLD);
	sigprocmask(SIG_SETMASK, &chld, NULL);
	sfd = signalfd(-1, &chld, SFD_CLOEXEC | SFD_NONBLOCK);
	if (sfd < 0)
		_exit(1);
	for (;;) {
		struct pollfd pf[2] = {{ctl, POLLIN, 0}, {sfd, POLLIN, 0}};
		struct fs_msg m;
		ssize_t n;
		int st;
		pid_t r;

		if (poll(pf, 2, -1) < 0 && errno != EINTR)
			break;
		if (pf[1].revents) {
			struct signalfd_siginfo si;
			while (read(sfd, &si, sizeof(si)) > 0)
				;
		}
		while ((r = waitpid(-1, &st, WNOHANG)) > 0) {
			for (uint32_t s = 0; s < SUP_MAX_WORKERS; s++)
				if (pid[s] == r) {
					struct fs_msg e = {FS_EXITED, s, r, st};
					pid[s] = 0;
					if (fsrv_send(ctl, &e, -1))
						goto out_kill_all;
				}
		}
		if (!pf[0].revents)
			continue;
		do
			n = recv(ctl, &m, sizeof(m), 0);
		while (n < 0 && errno == EINTR);
		if (n <= 0)
			break; /* the daemon closed: shut down */
		if (n != sizeof(m) || m.slot >= SUP_MAX_WORKERS)
			continue;
		if (m.op == FS_KILL) {
			if (pid[m.slot] > 0 && (int32_t)pid[m.slot] == m.pid)
				kill(pid[m.slot], SIGKILL);
		} else if (m.op == FS_SPAWN && pid[m.slot] == 0) {
			int sv[2];
			pid_t c;
			struct fs_msg rep = {FS_SPAWNED, m.slot, 0, 0};
			if (socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) < 0) {
				rep.op = FS_SPAWN_FAILED;
				rep.status = errno;
				if (fsrv_send(ctl, &rep, -1))
					goto out_kill_all;
				continue;
			}
			c = fork();
			if (c == 0) {
				close(ctl);
				close(sfd);
				close(sv[0]);
				worker_child(sv[1], worker_nice, self);
			}
			close(sv[1]);
			if (c < 0) {
				rep.op = FS_SPAWN_FAILED;
				rep.status = errno;
				close(sv[0]);
				if (fsrv_send(ctl, &rep, -1))
					goto out_kill_all;
				continue;
			}
			pid[m.slot] = c;
			rep.pid = c;
			int rc = fsrv_send(ctl, &rep, sv[0]);
			close(sv[0]);
			if (rc)
				goto out_kill_all;
		}
	}
out_kill_all:
	for (size_t s = 0; s < SUP_MAX_WORKERS; s++)
		if (pid[s] > 0)
			kill(pid[s], SIGKILL);
	for (size_t s = 0; s < SUP_MAX_WORKERS; s++)
		if (pid[s] > 0)
			while (waitpid(pid[s], NULL, 0) < 0 && errno == EINTR)
				;
	_exit(0);
}

/* "killed by SIGSEGV (Segmentation fault)" / "exited with status 3". */
void fsrv_describe_status(int st, char *buf, size_t size)
{
	if (WIFSIGNALED(st)) {
		const char *abbrev = sigabbrev_np(WTERMSIG(st));
		snprintf(buf, size, "killed by SIG%s (%s)", abbrev ? abbrev : "?",
			 strsignal(WTERMSIG(st)));
	} else if (WIFEXITED(st)) {
		snprintf(buf, size, "exited with status %d", WEXITSTATUS(st));
	} else {
		snprintf(buf, size, "ended with wait status 0x%x", (unsigned)st);
	}
}
