#include "daemon/hullbuild.h"

#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include "daemon/spool.h"
#include "lib/atomic_file.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/spool_layout.h"
#include "render/hull.h"
#include "render/hullio.h"
#include "render/render.h"
#include "workers/job.h"

void hb_init(struct hull_builder *h, int wake_fd, int nice)
{
	memset(h, 0, sizeof(*h));
	h->wake_fd = wake_fd;
	h->nice = nice;
}

int hb_build(const char *scan_dir, size_t *points, size_t *views, struct vt_err *err)
{
	struct rnd_model m;
	struct hull_opts o;
	char path[PATH_MAX + 64];
	int rc;

	memset(&m, 0, sizeof(m));
	hull_opts_default(&o);
	rc = rnd_model_load_views(scan_dir, &m, err);
	if (!rc)
		rc = rnd_model_build_hull(&m, &o, err);
	sl_path(scan_dir, SL_MODEL, path, sizeof(path));
	if (!rc)
		rc = af_mkdirs(path, err);
	if (!rc)
		rc = hullio_write(rnd_hull_path(scan_dir, path, sizeof(path)), &m.hull, err);
	if (points)
		*points = rc ? 0 : m.hull.n_points;
	if (views)
		*views = m.n_views;
	rnd_model_free(&m);
	return rc;
}

static void *hull_main(void *arg)
{
	struct hull_builder *h = arg;
	struct vt_err err = {{0}};
	char path[PATH_MAX + 64];
	double t0 = mono_s();
	uint64_t one = 1;
	int rc;

	/* below the daemon, like the workers */
	setpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid), h->nice);
	rc = hb_build(h->scan_dir, &h->points, &h->views, &err);
	h->rc = rc;
	snprintf(h->msg, sizeof(h->msg), "%s",
		 rc ? err.msg : rnd_hull_path(h->scan_dir, path, sizeof(path)));
	h->seconds = mono_s() - t0;
	h->finished = 1;
	if (write(h->wake_fd, &one, sizeof(one)) < 0) {
		/* the main loop polls once a second anyway */
	}
	return NULL;
}

void hb_step(struct hull_builder *h, struct supervisor *pool, struct ctrl_server *ctrl)
{

	if (h->running && h->finished) {
		pthread_join(h->thread, NULL);
		h->running = false;
		if (h->rc)
			vt_warn("scannerd", "hull of scan %s: %s", h->scan_id, h->msg);
		else
			vt_info("scannerd", "hull of scan %s: %zu points from %zu viewpoints in %.2f s: %s",
				h->scan_id, h->points, h->views, h->seconds, h->msg);
		ctrl_broadcast(ctrl, CTRL_EV_STATE, "scan.hull_done",
			       json_pack("{s:s, s:b, s:s, s:I, s:I, s:f}", "scan_id", h->scan_id, "ok",
					 h->rc == 0, "message", h->rc ? h->msg : "", "points",
					 (json_int_t)h->points, "views", (json_int_t)h->views,
					 "seconds", h->seconds));
	}
	/* the hull needs every silhouette: the first stage of the one stage table */
	if (!h->wanted || h->running ||
	    sup_pending(pool, job_viewpoint_stage(0)->name, h->want_prefix))
		return;
	h->wanted = false;
	snprintf(h->scan_id, sizeof(h->scan_id), "%s", h->want_id);
	snprintf(h->scan_dir, sizeof(h->scan_dir), "%s", h->want_dir);
	h->finished = 0;
	if (pthread_create(&h->thread, NULL, hull_main, h)) {
		vt_error("scannerd", "hull of scan %s: cannot start its thread", h->scan_id);
		return;
	}
	h->running = true;
	vt_info("scannerd", "scan %s: the last silhouette is in; building the hull", h->scan_id);
}

void hb_want(struct hull_builder *h, struct supervisor *pool, const char *spool_root,
	     json_t *params)
{
	const char *id = json_string_value(json_object_get(params, "scan_id"));
	const char *to = json_string_value(json_object_get(params, "to"));
	char caps[PATH_MAX + 16];
	struct stat st;

	if (!pool || !id || !to || strcmp(to, "done") || !spool_id_ok(id))
		return;
	if (h->running && !strcmp(h->scan_id, id))
		return;
	snprintf(h->want_id, sizeof(h->want_id), "%s", id);
	spool_dir(spool_root, id, h->want_dir, sizeof(h->want_dir));
	sl_tree_dir(h->want_dir, SL_CAPTURES, caps, sizeof(caps));
	if (stat(caps, &st) || !S_ISDIR(st.st_mode))
		return; /* a calibration: no viewpoints of its own */
	snprintf(h->want_prefix, sizeof(h->want_prefix), "%s/", caps);
	h->wanted = true;
}

bool hb_resume(struct hull_builder *h, struct supervisor *pool, const char *spool_root)
{
	struct spool_scan scans[1];
	char dir[PATH_MAX], hull[PATH_MAX + 64];
	struct vt_err err = {{0}};
	json_t *params;
	int n;

	if (!pool || spool_list(spool_root, scans, 1) < 1 ||
	    strcmp(scans[0].state, "done"))
		return false;
	spool_dir(spool_root, scans[0].id, dir, sizeof(dir));
	if (access(rnd_hull_path(dir, hull, sizeof(hull)), F_OK) == 0)
		return false;
	params = json_pack("{s:s, s:s}", "scan_id", scans[0].id, "to", "done");
	hb_want(h, pool, spool_root, params);
	json_decref(params);
	if (!h->wanted)
		return false; /* a calibration, or no captures */
	if ((n = sup_resume_scan(pool, dir, &err)) < 0)
		vt_error("scannerd", "re-queueing the fits of %s: %s", scans[0].id, err.msg);
	vt_info("scannerd", "scan %s is done but has no hull: %d fit jobs queued again, the "
		"hull follows its silhouettes", scans[0].id, n < 0 ? 0 : n);
	return true;
}

void hb_join(struct hull_builder *h)
{
	if (h->running)
		pthread_join(h->thread, NULL);
	h->running = false;
}
