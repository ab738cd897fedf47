/* job — the worker's job loop and stage table (workers/job.h). */
#include "workers/job.h"

#include <errno.h>
#include <limits.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "lib/atomic_file.h"
#include "lib/capture_set.h"
#include "lib/monoclock.h"
#include "lib/rig.h"
#include "proto/jobmsg.h"
#include "workers/alpha_run.h"
#include "workers/em_run.h"
#include "workers/fitio.h"
#include "workers/pca.h"

typedef int (*stage_fn)(const char *input, const char *output, const struct job_opts *o,
			char *summary, size_t summary_size, struct vt_err *err);

void job_opts_default(struct job_opts *o)
{
	memset(o, 0, sizeof(*o));
	alpha_opts_default(&o->alpha);
	em_opts_default(&o->em);
	pca_opts_default(&o->pca);
}

static void put_summary(char *summary, size_t size, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
static void put_summary(char *summary, size_t size, const char *fmt, ...)
{
	va_list ap;
	if (!summary || !size)
		return;
	va_start(ap, fmt);
	vsnprintf(summary, size, fmt, ap);
	va_end(ap);
}

static int stage_alpha(const char *input, const char *output, const struct job_opts *o,
		       char *summary, size_t summary_size, struct vt_err *err)
{
	struct capture_set cs;
	struct alpha_result res;
	int rc;

	if ((rc = cs_load(input, &cs, err)))
		return rc;
	double t0 = mono_s();
	if (!(rc = alpha_run(&cs, &o->alpha, &res, err))) {
		double t1 = mono_s();
		if (!(rc = fitio_write_alpha(output, &res, err)))
			put_summary(summary, summary_size,
				    "alpha: %zu object pixels (%zu filled as holes) of %zux%zu in %.3f s",
				    res.n_object, res.n_filled, cs.width, cs.height, t1 - t0);
		alpha_result_free(&res);
	}
	cs_free(&cs);
	return rc;
}

/* The silhouette: FILE if given, else OUT/alpha.exr if it exists; *have tells. */
static int load_alpha(const char *file, const char *output, struct vt_image *alpha, bool *have,
		      struct vt_err *err)
{
	char path[PATH_MAX];
	int rc;

	*have = false;
	if (!file) {
		if ((size_t)snprintf(path, sizeof(path), "%s/alpha.exr", output) >= sizeof(path))
			return vt_errf(err, -ENAMETOOLONG, "fit folder path too long: %.100s", output);
		if (access(path, R_OK))
			return 0;
		file = path;
	}
	if (!(rc = fitio_read_alpha(file, alpha, err)))
		*have = true;
	return rc;
}

/* One monitor's matte: em_run_monitor into OUT/<name>.exr/.json; its summary appended. */
static int envmatte_monitor(const struct capture_set *cs, int monitor, const char *name,
			    const struct vt_image *alpha, const struct job_opts *o,
			    const char *output, char *summary, size_t summary_size,
			    struct vt_err *err)
{
	struct vt_image em = {0}, blocks = {0};
	struct fitio_em_meta meta;
	struct em_opts opts = o->em;
	struct em_stats stats;
	int rc;

	memset(&meta, 0, sizeof(meta));
	meta.opts = &opts;
	meta.stats = &stats;
	if (o->threads > 0)
		opts.threads = o->threads;
	double t0 = mono_s();
	if ((rc = em_run_monitor(cs, monitor, alpha, &opts, &em, &blocks, &stats, err)))
		return rc;
	meta.seconds = mono_s() - t0;
	meta.mon_w = cs->monitor[monitor].width_px;
	meta.mon_h = cs->monitor[monitor].height_px;
	if (!(rc = fitio_write_envmatte_as(output, name, &em, &blocks, &meta, err)) && summary) {
		const struct em_stats *st = &stats;
		size_t used = strnlen(summary, summary_size);
		put_summary(summary + used, summary_size - used,
			    "%s%s: %zu object pixels (0/1/2 lobes: %zu/%zu/%zu, %zu saturated), "
			    "%zu background, %zu blocks, %zu sweeps, %.3f s (read %.3f, fit %.3f), "
			    "%.0f object px/s",
			    used ? "; " : "", name, st->n_object, st->lobes[0], st->lobes[1],
			    st->lobes[2], st->n_saturated, st->n_background, st->n_blocks,
			    st->n_sweeps, meta.seconds, st->seconds_read, st->seconds_fit,
			    st->n_object / (meta.seconds > 0 ? meta.seconds : 1e-9));
	}
	img_free(&em);
	img_free(&blocks);
	return rc;
}

/*
 * The back monitor's matte (envmatte.exr), and the bottom monitor's
 * (envmatte-bottom.exr) when the set has bottom-monitor sweeps (job.h).
 */
static int stage_envmatte(const char *input, const char *output, const struct job_opts *o,
			  char *summary, size_t summary_size, struct vt_err *err)
{
	struct capture_set cs;
	struct vt_image alpha = {0};
	bool have;
	int rc;

	if (summary && summary_size)
		summary[0] = 0;
	if ((rc = load_alpha(o->alpha_file, output, &alpha, &have, err)))
		return rc;
	if ((rc = cs_load(input, &cs, err)))
		goto out_free_alpha;
	size_t n_bottom = em_count_sweeps(&cs, RIG_BOTTOM);
	if (em_count_sweeps(&cs, RIG_BACK) || !n_bottom)
		rc = envmatte_monitor(&cs, RIG_BACK, "envmatte", have ? &alpha : NULL, o, output,
				      summary, summary_size, err);
	if (!rc && n_bottom)
		rc = envmatte_monitor(&cs, RIG_BOTTOM, "envmatte-bottom", have ? &alpha : NULL, o,
				      output, summary, summary_size, err);
	cs_free(&cs);
out_free_alpha:
	img_free(&alpha);
	return rc;
}

static int stage_pca(const char *input, const char *output, const struct job_opts *o,
		     char *summary, size_t summary_size, struct vt_err *err)
{
	struct capture_set cs;
	struct vt_image alpha = {0}, mask = {0};
	struct pca_opts po = o->pca;
	struct pca_model m;
	char path[PATH_MAX];
	bool have;
	int rc;

	if (o->threads > 0)
		po.threads = o->threads;
	if ((size_t)snprintf(path, sizeof(path), "%s/pca.bin", output) >= sizeof(path))
		return vt_errf(err, -ENAMETOOLONG, "fit folder path too long: %.100s", output);
	if ((rc = load_alpha(o->mask_file, output, &alpha, &have, err)))
		return rc;
	if (have) { /* the silhouette channel */
		if ((rc = img_alloc(&mask, alpha.width, alpha.height, 1, err)))
			goto out_free_alpha;
		for (size_t p = 0; p < alpha.width * alpha.height; p++)
			mask.data[p] = alpha.data[p * alpha.channels + (alpha.channels > 1)];
	}
	if ((rc = cs_load(input, &cs, err)))
		goto out_free_alpha;
	double t0 = mono_s();
	if (!(rc = pca_run(&cs, have ? &mask : NULL, &po, &m, err))) {
		double t1 = mono_s();
		if (!(rc = pca_write(path, &m, err))) {
			size_t over = 0;
			for (size_t b = 0; b < m.n_blocks; b++)
				over += m.block[b].rms_error > m.rms_bound * (1 + 1e-6);
			char floor[96] = "";
			if (m.noise_rms > 0)
				snprintf(floor, sizeof(floor), ", noise floor RMS %.4g%s", m.noise_rms,
					 m.noise_from_captures ? " (the captures' variance)" : "");
			put_summary(summary, summary_size,
				    "pca: %zu blocks of %u images, mean k %.2f, RMS %.4g (bound %.4g = "
				    "%.3g of mean radiance %.4g%s), %zu blocks over the bound, "
				    "compression %.1fx, %.3f s",
				    m.n_blocks, m.n_images, pca_mean_k(&m), m.rms_error, m.rms_bound,
				    po.rms_rel, m.mean_radiance, floor, over, pca_compression_ratio(&m),
				    t1 - t0);
		}
		pca_free(&m);
	}
	cs_free(&cs);
out_free_alpha:
	img_free(&alpha);
	img_free(&mask);
	return rc;
}

/* The socket job_serve() answers on (test faults write garbage to it). */
static int serve_fd = -1;

/* Test-only faults (VT_POOL_TEST_STAGES=1): the input names the fault. */
static int stage_crash_test(const char *input, const char *output, const struct job_opts *o,
			    char *summary, size_t summary_size, struct vt_err *err)
{
	const char *name = strrchr(input, '/');
	struct timespec ts;

	(void)output;
	(void)o;
	(void)summary;
	(void)summary_size;
	name = name ? name + 1 : input;
	if (!strcmp(name, "segv") || !strcmp(name, "abort") || !strcmp(name, "kill")) {
		int sig = name[0] == 's' ? SIGSEGV : name[0] == 'a' ? SIGABRT : SIGKILL;
		signal(sig, SIG_DFL); /* past any sanitizer's handler */
		raise(sig);
		_exit(99);
	}
	if (!strcmp(name, "exit"))
		_exit(3);
	if ((!strcmp(name, "garbage") || !strcmp(name, "oversize")) && serve_fd >= 0) {
		static char junk[JM_MAX_BYTES + 100];
		size_t n = name[0] == 'g' ? 7 : sizeof(junk);
		memset(junk, 'j', sizeof(junk));
		if (send(serve_fd, junk, n, MSG_NOSIGNAL) < 0)
			return vt_errf(err, -errno, "crash-test: send: %s", strerror(errno));
		return 0;
	}
	if (!strcmp(name, "close") && serve_fd >= 0) { /* deaf but alive */
		close(serve_fd);
		for (;;)
			pause();
	}
	if (!strcmp(name, "hang"))
		for (;;)
			pause();
	if (!strcmp(name, "fail"))
		return vt_errf(err, -VT_EDEVICE, "crash-test: asked to fail on %s", input);
	if (!strncmp(name, "spin-", 5)) { /* CPU-bound for MS ms (priority benchmarks) */
		long ms = strtol(name + 5, NULL, 10);
		double end = mono_s() + (ms > 0 && ms <= 60000 ? (double)ms : 0) * 1e-3;
		volatile double x = 1;
		while (mono_s() < end)
			for (int i = 0; i < 10000; i++)
				x = x * 1.0000001 + 1e-9;
		return 0;
	}
	if (!strncmp(name, "sleep-", 6)) {
		long ms = strtol(name + 6, NULL, 10);
		if (ms < 0 || ms > 60000)
			ms = 0;
		ts.tv_sec = ms / 1000;
		ts.tv_nsec = (ms % 1000) * 1000000L;
		while (nanosleep(&ts, &ts) && errno == EINTR)
			;
	}
	return 0;
}

struct stage {
	struct job_stage info;
	stage_fn fn;
	bool test_only;
};

/* The viewpoint's stages first, in their order (JOB_VIEWPOINT_STAGES), then the test stages. */
static const struct stage stages[] = {
	{{"alpha", "backdrop", -1}, stage_alpha, false},
	{{"envmatte", "sweep", 0}, stage_envmatte, false},
	{{"pca", NULL, 0}, stage_pca, false},
	{{"crash-test", NULL, -1}, stage_crash_test, true},
};
_Static_assert(JOB_VIEWPOINT_STAGES <= sizeof(stages) / sizeof(stages[0]), "the viewpoint's stages");

static bool test_stages_enabled(void)
{
	const char *e = getenv("VT_POOL_TEST_STAGES");
	return e && !strcmp(e, "1");
}

static const struct stage *find_stage(const char *name)
{
	for (size_t i = 0; i < sizeof(stages) / sizeof(stages[0]); i++)
		if (!strcmp(stages[i].info.name, name))
			return stages[i].test_only && !test_stages_enabled() ? NULL : &stages[i];
	return NULL;
}

bool job_stage_known(const char *name)
{
	return name && find_stage(name) != NULL;
}

const struct job_stage *job_viewpoint_stage(size_t i)
{
	return i < JOB_VIEWPOINT_STAGES ? &stages[i].info : NULL;
}

int job_viewpoint_stage_index(const char *name)
{
	for (int i = 0; i < JOB_VIEWPOINT_STAGES; i++)
		if (!strcmp(stages[i].info.name, name))
			return i;
	return -1;
}

int job_run(const char *name, const char *input, const char *output, int threads,
	    struct vt_err *err)
{
	struct job_opts o;
	job_opts_default(&o);
	o.threads = threads;
	return job_run_opts(name, input, output, &o, NULL, 0, err);
}

int job_run_opts(const char *name, const char *input, const char *output,
		 const struct job_opts *o, char *summary, size_t summary_size, struct vt_err *err)
{
	const struct stage *st = find_stage(name);
	int rc;

	if (summary && summary_size)
		summary[0] = 0;
	if (!st) {
		char names[64] = "";
		for (size_t i = 0; i < JOB_VIEWPOINT_STAGES; i++)
			snprintf(names + strlen(names), sizeof(names) - strlen(names), "%s%s",
				 i ? ", " : "", stages[i].info.name);
		return vt_errf(err, -VT_EMISSING, "unknown stage \"%.40s\" (%s)", name, names);
	}
	if ((rc = af_mkdirs(output, err)))
		return vt_err_prefix(err, rc, "%s on %s", name, input);
	if ((rc = st->fn(input, output, o, summary, summary_size, err)))
		return vt_err_prefix(err, rc, "%s on %s", name, input);
	return 0;
}

static int send_msg(int fd, const struct jm_msg *m)
{
	unsigned char buf[JM_MAX_BYTES];
	size_t len;
	ssize_t n;

	if (jm_encode(m, buf, sizeof(buf), &len, NULL))
		return -VT_ERANGE;
	do
		n = send(fd, buf, len, MSG_NOSIGNAL);
	while (n < 0 && errno == EINTR);
	return n == (ssize_t)len ? 0 : -(n < 0 ? errno : EIO);
}

int job_serve(int fd)
{
	unsigned char buf[JM_MAX_BYTES + 1];
	struct jm_msg in, out;
	int rc = 0;

	serve_fd = fd;
	memset(&out, 0, sizeof(out));
	out.type = JM_HELLO;
	out.pid = (uint32_t)getpid();
	if ((rc = send_msg(fd, &out)))
		goto out_close;
	for (;;) {
		struct vt_err err = {{0}};
		ssize_t n;
		double t0;
		do /* MSG_TRUNC: the real length, so an oversized message is seen as such */
			n = recv(fd, buf, sizeof(buf), MSG_TRUNC);
		while (n < 0 && errno == EINTR);
		if (n == 0)
			break;
		if (n < 0) {
			rc = -errno;
			break;
		}
		memset(&out, 0, sizeof(out));
		out.type = JM_RESULT;
		t0 = mono_s();
		if ((size_t)n > JM_MAX_BYTES) {
			out.status = -VT_EFORMAT;
			snprintf(out.message, sizeof(out.message),
				 "job message: %zd bytes, more than %u", n, JM_MAX_BYTES);
		} else if ((out.status = jm_decode(buf, (size_t)n, &in, &err))) {
			snprintf(out.message, sizeof(out.message), "%s", err.msg);
		} else if (in.type != JM_JOB) {
			out.status = -VT_EFORMAT;
			snprintf(out.message, sizeof(out.message),
				 "job message: a worker takes only job messages, got %s",
				 jm_type_name(in.type));
		} else {
			out.status = job_run(in.stage, in.input, in.output, (int)in.threads, &err);
			if (out.status)
				snprintf(out.message, sizeof(out.message), "%s",
					 vt_err_msg(&err, out.status));
		}
		out.job_id = in.job_id ? in.job_id : UINT64_MAX; /* unknown job: all ones */
		out.elapsed_us = (uint64_t)((mono_s() - t0) * 1e6);
		if ((rc = send_msg(fd, &out)))
			break;
	}
out_close:
	close(fd);
	return rc;
}
