#include "lib/spool_layout.h"

#include <stdarg.h>
#include <stdio.h>

__attribute__((format(printf, 3, 4)))
static const char *put(char *buf, size_t size, const char *fmt, ...)
{
	va_list ap;
	int n;

	va_start(ap, fmt);
	n = vsnprintf(buf, size, fmt, ap);
	va_end(ap);
	return n >= 0 && (size_t)n < size ? buf : NULL;
}

const char *sl_viewpoint_dir(const char *spool, size_t pos, int cam, char *buf, size_t size)
{
	return put(buf, size, "%s/" SL_CAPTURES "/p%03zu/c%d", spool, pos, cam);
}

const char *sl_fit_dir(const char *spool, size_t pos, int cam, char *buf, size_t size)
{
	return put(buf, size, "%s/" SL_FIT "/p%03zu/c%d", spool, pos, cam);
}

const char *sl_tree_dir(const char *spool, const char *tree, char *buf, size_t size)
{
	return put(buf, size, "%s/%s", spool, tree);
}

const char *sl_viewpoint_named(const char *spool, const char *tree, const char *pos_dir,
			       const char *cam_dir, char *buf, size_t size)
{
	return put(buf, size, "%s/%s/%s/%s", spool, tree, pos_dir, cam_dir);
}

const char *sl_path(const char *spool, enum sl_file file, char *buf, size_t size)
{
	static const char *const name[] = {
		[SL_PLAN] = "plan.json",
		[SL_RIG] = "rig.json",
		[SL_JOURNAL] = "journal",
		[SL_JOBS_JOURNAL] = "jobs.journal",
		[SL_MODEL] = "model",
		[SL_HULL] = "model/hull.bin",
		[SL_COMPLETE] = "model/complete.json",
		[SL_JOB_LOCKS] = "jobs.locks",
	};
	return put(buf, size, "%s/%s", spool, name[file]);
}
