/*
 * spool_layout — where things are inside one scan's spool folder (DESIGN §3),
 * and the only place that spells those paths, for the daemon that fills a
 * spool, the pool that fits it, the renderer that reads it and the tests:
 *
 *   <spool>/plan.json, rig.json        the plan as started, the rig in force
 *   <spool>/journal, jobs.journal      the scan's and the fitting jobs' journals
 *   <spool>/captures/p<pos>/c<cam>/    a viewpoint's capture set (captures.json)
 *   <spool>/fit/p<pos>/c<cam>/         its fit results (workers/fitio.h)
 *   <spool>/model/hull.bin             the opacity hull (render/hullio.h)
 *   <spool>/model/complete.json        the model marked complete (workers/joblist.h)
 *   <spool>/jobs.locks/                one lock file per job run (workers/joblist.h)
 *
 * <pos> has at least three digits (p000), <cam> none extra (c0). The names of
 * the files in a fit folder are workers/fitio.h's; in a capture set, the
 * set's own captures.json says them.
 *
 * Every function writes the path into buf (size bytes, always terminated)
 * and returns buf, or NULL when the path did not fit (buf then holds it cut
 * short). No allocation, no file access.
 */
#ifndef VT_SPOOL_LAYOUT_H
#define VT_SPOOL_LAYOUT_H

#include <stddef.h>

/* The two trees of per-viewpoint folders, for sl_viewpoint_named. */
#define SL_CAPTURES "captures"
#define SL_FIT "fit"

/* <spool>/captures/p<pos>/c<cam> */
const char *sl_viewpoint_dir(const char *spool, size_t pos, int cam, char *buf, size_t size);
/* <spool>/fit/p<pos>/c<cam> */
const char *sl_fit_dir(const char *spool, size_t pos, int cam, char *buf, size_t size);
/* <spool>/<tree> (SL_CAPTURES, SL_FIT) */
const char *sl_tree_dir(const char *spool, const char *tree, char *buf, size_t size);
/*
 * <spool>/<tree>/<pos_dir>/<cam_dir>: a viewpoint's folder by the names a
 * listing of <spool>/captures found (as they are, so p7 stays p7).
 */
const char *sl_viewpoint_named(const char *spool, const char *tree, const char *pos_dir,
			       const char *cam_dir, char *buf, size_t size);
/* The spool's own files and folders, for sl_path. */
enum sl_file {
	SL_PLAN,                /* plan.json */
	SL_RIG,                 /* rig.json */
	SL_JOURNAL,             /* journal: the scan's */
	SL_JOBS_JOURNAL,        /* jobs.journal: the fitting jobs' */
	SL_MODEL,               /* model (folder) */
	SL_HULL,                /* model/hull.bin */
	SL_COMPLETE,            /* model/complete.json */
	SL_JOB_LOCKS,           /* jobs.locks (folder) */
};
/* <spool>/<the file's name> */
const char *sl_path(const char *spool, enum sl_file file, char *buf, size_t size);

#endif
