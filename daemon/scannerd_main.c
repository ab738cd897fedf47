/*
 * scannerd — the scanner daemon (DESIGN §2, §7): the control socket, the
 * sequencer, the journal; under systemd Type=notify with a watchdog.
 *
 *   scannerd --config etc/scannerd.conf [--log-level debug] [--no-resume]
 *   scannerd --describe-config | --check-config --config FILE
 *
 * Start-up order matters:
 *   1. read the config (nothing else is running yet);
 *   2. fork the worker pool HERE (daemon/supervisor.h: a fork server that forks
 *      every worker, replacements included), while the process is still
 *      single-threaded and before libusb or Aravis are initialised (both
 *      start threads and hold fds and USB/GigE sessions a child must not
 *      inherit); children close every fd but their own socket;
 *   3. signals (handlers only set flags), the wake eventfd;
 *   4. bind the control socket;
 *   5. create the sequencer; devices (libusb, Aravis, libmodbus) are opened
 *      only by the sequencer thread when a scan starts or resumes;
 *   6. READY=1 to systemd, then the main loop: poll on the socket, the
 *      sequencer's eventfd and the signal pipe; WATCHDOG=1 from the loop, so
 *      a stuck loop gets the daemon restarted; STATUS= on every change.
 * SIGTERM/SIGINT stop the scan at a step boundary without ending it: the
 * journal makes the next start resume it.
 */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <systemd/sd-daemon.h>

#include "daemon/config.h"
#include "daemon/control.h"
#include "daemon/hullbuild.h"
#include "daemon/methods.h"
#include "daemon/supervisor.h"
#include "daemon/scannerd.h"
#include "daemon/sequencer.h"
#include "daemon/spool.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/spool_layout.h"

static volatile sig_atomic_t got_stop, got_child;
static int sig_pipe[2] = {-1, -1};

static void on_signal(int sig)
{
	int saved = errno;
	char c = 0;

	if (sig == SIGCHLD)
		got_child = 1;
	else
		got_stop = 1;
	if (sig_pipe[1] >= 0 && write(sig_pipe[1], &c, 1) < 0) {
		/* pipe full: the loop wakes anyway */
	}
	errno = saved;
}

/*
 * A viewpoint's capture set is complete: queue its fits (alpha, then
 * envmatte and pca, which read its alpha.exr) into <scan>/fit/pPPP/cC (as
 * captures/pPPP/cC), results journaled in <scan>/jobs.journal (the main
 * loop's own journal: the scan journal has one writer, the sequencer thread).
 * When a scan (re)starts running, the viewpoints finished before a restart
 * whose jobs have no result yet are queued again.
 */
static void queue_fit_jobs(struct scannerd *d, const char *method, json_t *params)
{
	const char *id = json_string_value(json_object_get(params, "scan_id"));
	const char *in = json_string_value(json_object_get(params, "dir"));
	json_t *pos = json_object_get(params, "position"), *cam = json_object_get(params, "camera");
	char scan[PATH_MAX], out[PATH_MAX], journal[PATH_MAX];
	struct vt_err err = {{0}};

	if (d->slurm) { /* pool = slurm: the same events, to the cluster (daemon/slurm.h) */
		slurm_on_event(d->slurm, d->cfg.spool_dir, method, params);
		return;
	}
	if (!d->pool || !id || !*id || !spool_id_ok(id))
		return;
	spool_dir(d->cfg.spool_dir, id, scan, sizeof(scan));
	if (!strcmp(method, "scan.state_changed")) {
		const char *to = json_string_value(json_object_get(params, "to"));
		if (to && !strcmp(to, "running") && sup_resume_scan(d->pool, scan, &err) < 0)
			vt_error("scannerd", "re-queueing the fits of %s: %s", id, err.msg);
		return;
	}
	if (!in || !json_is_integer(pos) || !json_is_integer(cam))
		return;
	if (json_integer_value(pos) < 0 || json_integer_value(cam) < 0)
		return;
	sl_fit_dir(scan, (size_t)json_integer_value(pos), (int)json_integer_value(cam), out,
		   sizeof(out));
	sl_path(scan, SL_JOBS_JOURNAL, journal, sizeof(journal));
	if (sup_submit_viewpoint(d->pool, in, out, journal, &err) < 0)
		vt_error("scannerd", "queueing the fits of %s: %s", in, err.msg);
}

static void broadcast(void *user, unsigned topic, const char *method, json_t *params)
{
	struct scannerd *d = user;

	if (!strcmp(method, "scan.viewpoint_done") || !strcmp(method, "scan.state_changed"))
		queue_fit_jobs(d, method, params);
	if (!strcmp(method, "scan.state_changed"))
		hb_want(&d->hull, d->pool, d->cfg.spool_dir, params);
	ctrl_broadcast(d->ctrl, topic, method, params);
}

static void usage(FILE *f)
{
	fprintf(f, "usage: scannerd --config FILE [--log-level LEVEL] [--no-resume]\n"
		   "       scannerd --check-config --config FILE\n"
		   "       scannerd --describe-config\n");
}

/* The command line: 0 to run, else 1 + the exit status (help, usage errors). */
struct args {
	const char *config, *level;
	bool check, no_resume;
};

static int parse_args(int argc, char **argv, struct args *a)
{
	memset(a, 0, sizeof(*a));
	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--config") && i + 1 < argc)
			a->config = argv[++i];
		else if (!strcmp(argv[i], "--log-level") && i + 1 < argc)
			a->level = argv[++i];
		else if (!strcmp(argv[i], "--check-config"))
			a->check = true;
		else if (!strcmp(argv[i], "--no-resume"))
			a->no_resume = true;
		else if (!strcmp(argv[i], "--describe-config")) {
			cfg_describe(stdout);
			return 1;
		} else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
			usage(stdout);
			return 1;
		} else {
			usage(stderr);
			return 3;
		}
	}
	if (!a->config) {
		usage(stderr);
		return 3;
	}
	return 0;
}

/*
 * Steps 1 and 2 (before any thread): the config, the spool's access, the
 * worker pool. 0 to go on, else 1 + the exit status.
 */
static int start_config_and_pool(struct scannerd *d, const struct args *a)
{
	struct vt_err err = {{0}};
	int rc;

	/* 1. config */
	cfg_defaults(&d->cfg);
	if (cfg_load(a->config, &d->cfg, &err)) {
		fprintf(stderr, "scannerd: %s\n", err.msg);
		return 2;
	}
	if (a->level && cfg_set(&d->cfg, "log_level", a->level, &err)) {
		fprintf(stderr, "scannerd: --log-level: %s\n", err.msg);
		return 3;
	}
	vt_log_set_level((enum vt_log_level)vt_log_parse_level(d->cfg.log_level));
	if (a->check) {
		printf("%s: ok\n", a->config);
		return 1;
	}
	if (a->no_resume)
		d->cfg.resume_on_start = false;
	/* who may read the scans: before the pool forks, before any file is written */
	if (spool_prepare_root(d->cfg.spool_dir, d->cfg.spool_access, d->cfg.spool_group, &err)) {
		vt_error("scannerd", "%s", err.msg);
		return 2;
	}
	/* 2. the worker pool forks here, before any thread exists (or: the Slurm backend's thread) */
	if (!strcmp(d->cfg.pool, "slurm")) {
		if ((rc = slurm_create(&d->cfg, &d->slurm, &err))) {
			vt_error("scannerd", "%s", err.msg);
			return 2;
		}
	} else {
		struct sup_config pc;
		sup_config_default(&pc);
		pc.workers = (size_t)d->cfg.workers; /* bounded by the config table */
		pc.nice = (int)d->cfg.worker_nice;
		pc.job_timeout_ms = d->cfg.job_timeout_s * 1000;
		pc.max_attempts = (unsigned)d->cfg.job_attempts;
		pc.threads_per_job = (int)d->cfg.threads_per_job;
		if ((rc = sup_create(&pc, &d->pool, &err))) {
			vt_error("scannerd", "%s", err.msg);
			return 2;
		}
	}
	return 0;
}

/* Step 3: signal handlers that only set flags, and the wake eventfd (-1 on error). */
static int start_signals(void)
{
	int wake_fd;

	if (pipe2(sig_pipe, O_CLOEXEC | O_NONBLOCK) < 0) {
		vt_error("scannerd", "pipe: %s", strerror(errno));
		return -1;
	}
	{
		struct sigaction sa;
		memset(&sa, 0, sizeof(sa));
		sa.sa_handler = on_signal;
		sigemptyset(&sa.sa_mask);
		sa.sa_flags = SA_RESTART;
		sigaction(SIGTERM, &sa, NULL);
		sigaction(SIGINT, &sa, NULL);
		sigaction(SIGCHLD, &sa, NULL);
		sa.sa_handler = SIG_IGN;
		sigaction(SIGPIPE, &sa, NULL);
	}
	wake_fd = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
	if (wake_fd < 0) {
		vt_error("scannerd", "eventfd: %s", strerror(errno));
		return -1;
	}
	return wake_fd;
}

/* Steps 4 and 5: the control socket, the sequencer, the unfinished scan resumed. */
static int start_control_and_sequencer(struct scannerd *d, int wake_fd)
{
	struct vt_err err = {{0}};
	const struct ctrl_method *methods;
	struct ctrl_config cc;
	size_t n_methods;
	int rc;

	/* 4. the control socket */
	{
		char dir[sizeof(d->cfg.control_socket)];
		char *slash;
		snprintf(dir, sizeof(dir), "%s", d->cfg.control_socket);
		slash = strrchr(dir, '/');
		if (slash && slash != dir) {
			*slash = 0;
			/* observers of control_group must reach the socket, whatever spool_access */
			if (mkdir(dir, 0755) == 0)
				chmod(dir, 0755);
		}
	}
	memset(&cc, 0, sizeof(cc));
	cc.path = d->cfg.control_socket;
	cc.group = d->cfg.control_group;
	cc.operator_group = d->cfg.operator_group;
	cc.max_clients = (size_t)d->cfg.max_clients;
	cc.operator_slots = (size_t)d->cfg.operator_slots;
	cc.max_observers_per_uid = (size_t)d->cfg.max_observers_per_uid;
	cc.max_line_bytes = (size_t)d->cfg.max_message_bytes;
	cc.max_output_bytes = (size_t)d->cfg.client_buffer_bytes;
	methods = methods_table(&n_methods);
	if ((rc = ctrl_open(&cc, methods, n_methods, d, &d->ctrl, &err))) {
		vt_error("scannerd", "%s", err.msg);
		return rc;
	}
	hb_init(&d->hull, wake_fd, (int)d->cfg.worker_nice);
	/* 5. the sequencer (its thread and the devices come with the first scan) */
	if ((rc = seq_create(&d->cfg, wake_fd, &d->seq, &err))) {
		vt_error("scannerd", "%s", err.msg);
		return rc;
	}
	if (d->cfg.resume_on_start) {
		rc = seq_resume_unfinished(d->seq, &err);
		if (rc < 0)
			vt_error("scannerd", "resuming the unfinished scan: %s", err.msg);
		if (rc == 0 && !hb_resume(&d->hull, d->pool, d->cfg.spool_dir))
			slurm_resume_done(d->slurm, d->cfg.spool_dir);
	}
	return 0;
}

/*
 * Step 6: the main loop, until SIGTERM/SIGINT: poll the control socket,
 * the wake eventfd, the signal pipe and the pool; route the sequencer's
 * events; watchdog and STATUS= to systemd.
 */
static void main_loop(struct scannerd *d, int wake_fd, struct pollfd *fds)
{
	uint64_t wd_usec = 0;
	long long last_wd = 0, last_status = 0;
	char last_line[512] = "";

	if (sd_watchdog_enabled(0, &wd_usec) <= 0)
		wd_usec = 0;
	sd_notifyf(0, "READY=1\nSTATUS=listening on %s", d->cfg.control_socket);
	vt_info("scannerd", "listening on %s (pid %d)", d->cfg.control_socket, (int)getpid());
	while (!got_stop) {
		size_t n = ctrl_fill(d->ctrl, fds, ctrl_max_fds(d->ctrl));
		int timeout = wd_usec ? (int)(wd_usec / 4000) : 1000;
		char line[512];
		long long t;
		fds[n].fd = wake_fd;
		fds[n].events = POLLIN;
		fds[n].revents = 0;
		fds[n + 1].fd = sig_pipe[0];
		fds[n + 1].events = POLLIN;
		fds[n + 1].revents = 0;
		if (timeout > 1000)
			timeout = 1000;
		if (ctrl_has_work(d->ctrl))
			timeout = 0; /* pipelined requests wait in a client's buffer */
		size_t np = sup_fill(d->pool, fds + n + 2, sup_max_fds(d->pool));
		if (poll(fds, n + 2 + np, timeout) < 0 && errno != EINTR) {
			vt_error("scannerd", "poll: %s", strerror(errno));
			return;
		}
		ctrl_handle(d->ctrl, fds, n);
		sup_handle(d->pool, fds + n + 2, np);
		if (fds[n].revents & POLLIN) {
			uint64_t v;
			if (read(wake_fd, &v, sizeof(v)) < 0) {
				/* EAGAIN: nothing new */
			}
		}
		seq_drain_events(d->seq, broadcast, d);
		sup_handle(d->pool, NULL, 0); /* hand out the jobs just queued */
		hb_step(&d->hull, d->pool, d->ctrl);
		slurm_step(d->slurm, d->ctrl);
		if (fds[n + 1].revents & POLLIN) {
			char buf[64];
			while (read(sig_pipe[0], buf, sizeof(buf)) > 0)
				;
		}
		if (got_child) {
			got_child = 0;
			while (waitpid(-1, NULL, WNOHANG) > 0)
				;
		}
		t = mono_ms();
		if (wd_usec && t - last_wd >= (long long)(wd_usec / 2000)) {
			sd_notify(0, "WATCHDOG=1");
			last_wd = t;
		}
		if (t - last_status >= 1000) {
			seq_status_line(d->seq, line, sizeof(line));
			if (strcmp(line, last_line)) {
				sd_notifyf(0, "STATUS=%s", line);
				snprintf(last_line, sizeof(last_line), "%s", line);
			}
			last_status = t;
		}
	}
}

int main(int argc, char **argv)
{
	struct scannerd d;
	struct args a;
	struct pollfd *fds = NULL;
	int wake_fd = -1, rc, status = 1;

	memset(&d, 0, sizeof(d));
	hb_init(&d.hull, -1, 0);
	if ((rc = parse_args(argc, argv, &a)))
		return rc - 1;
	if ((rc = start_config_and_pool(&d, &a)))
		return rc - 1;
	if ((wake_fd = start_signals()) < 0)
		goto out;
	if (start_control_and_sequencer(&d, wake_fd))
		goto out;
	fds = calloc(ctrl_max_fds(d.ctrl) + 2 + sup_max_fds(d.pool), sizeof(*fds));
	if (!fds)
		goto out;
	main_loop(&d, wake_fd, fds);
	sd_notify(0, "STOPPING=1\nSTATUS=stopping");
	vt_info("scannerd", "stopping");
	status = 0;
out:
	hb_join(&d.hull);
	seq_destroy(d.seq);
	sup_destroy(d.pool);
	slurm_destroy(d.slurm);
	ctrl_close(d.ctrl);
	free(fds);
	if (wake_fd >= 0)
		close(wake_fd);
	return status;
}
