/*
 * hullbuild — scannerd's builder of a finished scan's opacity hull.
 *
 * Once a scan is done and the last of its alpha fits is in, the hull is
 * built (render/hull.h, as `scanrender hull SPOOL`) into SCAN/model/hull.bin
 * on a thread of its own, nice'd like the workers; its end is the
 * notification "scan.hull_done" (topic state). One build at a time; a scan
 * that ends during a build waits for it. Driven from the main loop only.
 */
#ifndef VT_HULLBUILD_H
#define VT_HULLBUILD_H

#include <limits.h>
#include <pthread.h>
#include <stdbool.h>
#include <stddef.h>

#include <jansson.h>

#include "daemon/control.h"
#include "daemon/supervisor.h"

struct hull_builder {
	char scan_id[128], scan_dir[PATH_MAX];          /* the running build's (thread reads) */
	char want_id[128], want_dir[PATH_MAX], want_prefix[PATH_MAX + 16]; /* the next one */
	bool wanted, running;
	pthread_t thread;
	int wake_fd;            /* written once when a build ends (the main loop's eventfd) */
	int nice;
	_Atomic int finished;   /* the thread is done: join it */
	int rc;
	size_t points, views;
	double seconds;
	char msg[512];
};

/*
 * Build scan_dir's hull into model/hull.bin with the default options, as the
 * builder thread does (and `scanfit run SPOOL hull`, workers/joblist.h):
 * the same code, the same file. points and views (may be NULL) get the counts.
 */
int hb_build(const char *scan_dir, size_t *points, size_t *views, struct vt_err *err);

/* A zeroed builder that wakes the main loop through wake_fd; builds at nice +nice. */
void hb_init(struct hull_builder *h, int wake_fd, int nice);
/*
 * On "scan.state_changed" (params borrowed): a scan (not a calibration)
 * that went "done" has its hull wanted once its alpha fits are in.
 */
void hb_want(struct hull_builder *h, struct supervisor *pool, const char *spool_root,
	     json_t *params);
/* From every main loop pass: reap a finished build (and notify), start a wanted one. */
void hb_step(struct hull_builder *h, struct supervisor *pool, struct ctrl_server *ctrl);
/*
 * After a restart: the newest scan, done but without its hull (scannerd was
 * stopped or killed after the last viewpoint, before model/hull.bin), gets
 * its unfinished fits queued again and its hull wanted, as if it had just
 * ended. Returns whether it did.
 */
bool hb_resume(struct hull_builder *h, struct supervisor *pool, const char *spool_root);
/* Wait for a running build (shutdown). */
void hb_join(struct hull_builder *h);

#endif
