/*
 * spool — the scan's folder on disk (DESIGN §3): spool/<scan-id>/ with
 * plan.json, rig.json, journal, captures/p<pos>/c<cam>/<stem>.exr and each
 * viewpoint's captures.json. Every file appears whole or not at all
 * (lib/atomic_file.h); stale "*.tmp" files of an interrupted write are
 * removed on resume. Also: finding an unfinished scan to resume, free space.
 * The alpha references of calibration runs live beside the scans, in
 * <root>/references/<plan>/ (daemon/sequencer.h, seq_calibrate); spool_list
 * does not list them.
 */
#ifndef VT_SPOOL_H
#define VT_SPOOL_H

#include <limits.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"

/* A new scan id "YYYYmmdd-HHMMSS-<plan>" (UTC) into buf. */
void spool_new_id(const char *plan_name, char *buf, size_t size);
/* Whether id is a safe folder name (no '/', no leading '.', [A-Za-z0-9._-]). */
bool spool_id_ok(const char *id);
/* "<root>/<id>" into buf. */
const char *spool_dir(const char *root, const char *id, char *buf, size_t size);
/*
 * "<scan dir>/captures/p<pos>/c<cam>" into buf: lib/spool_layout.h
 * sl_viewpoint_dir, returning buf even when cut short.
 */
const char *spool_viewpoint_dir(const char *scan_dir, size_t pos, int cam, char *buf,
				size_t size);
/* Remove every "*.tmp" under dir (recursively); returns how many. */
size_t spool_remove_tmp(const char *dir);
/*
 * Before anything writes the spool: who may read it. access is "private",
 * "group" or "world": the process umask becomes 077, 027 or 022, so every
 * folder and file the daemon and its workers create is 0700/0600,
 * 0750/0640 or 0755/0644. The root is created if needed; with group (a
 * name or gid; "" keeps the root's group) it is given that group, and
 * group/world access set the setgid bit on it, so scan folders inherit
 * the group (a root the daemon does not own keeps its mode, with a
 * warning). Existing folders below keep their modes. Errors (the root
 * cannot be created, the group is unknown or cannot be given) name the
 * root and the group.
 */
int spool_prepare_root(const char *root, const char *access, const char *group,
		       struct vt_err *err);
/* Free space for unprivileged writers at path, MiB (-1 on error). */
long long spool_free_mb(const char *path);
/* Write a radiance image as tiled half-float RGB EXR atomically; bytes written into *bytes. */
int spool_write_exr(const char *path, const struct vt_image *img, size_t tile_px,
		    uint64_t *bytes, struct vt_err *err);
/*
 * The same with the HDR merge's per-pixel flags (W x H x 1, workers/hdr.h)
 * as a fourth half channel named "flags" beside R, G, B: the value is the
 * OR of HDR_SATURATED (1: saturated in every exposure, radiance a lower
 * bound) and HDR_DARK (2: dark in every exposure, from the longest alone),
 * 0 for a good pixel; exact in half. With var (W x H x 3, may be NULL;
 * hdr_merge_var) also three float channels "variance.R", "variance.G",
 * "variance.B": each channel's radiance variance, and the file is then
 * uncompressed (noisy samples and float variances barely compress; reading
 * them uncompressed is cheaper than inflating the ZIP of the radiance alone).
 * Readers of R, G, B by name are unaffected (the capture format: lib/capture_set.h).
 */
int spool_write_capture(const char *path, const struct vt_image *rad,
			const struct vt_image *var, const struct vt_image *flags, size_t tile_px,
			uint64_t *bytes, struct vt_err *err);
/*
 * Both, leaving the file whole at "<path>.tmp" (closed, not synced, not
 * renamed; *bytes its size) for the caller to commit, alone (af_commit) or
 * with the other files of a batch of steps (lib/atomic_file.h); until then
 * a crash leaves at most a stale .tmp, which resume removes.
 */
int spool_write_exr_uncommitted(const char *path, const struct vt_image *img, size_t tile_px,
				uint64_t *bytes, struct vt_err *err);
int spool_write_capture_uncommitted(const char *path, const struct vt_image *rad,
				    const struct vt_image *var, const struct vt_image *flags,
				    size_t tile_px, uint64_t *bytes, struct vt_err *err);

/* One scan found in the spool root. */
struct spool_scan {
	char id[128];
	char plan[64];
	char state[16];         /* "done", "aborted", "unfinished" or "damaged" */
	uint64_t steps_done, steps_total;
	char problem[768];      /* state "damaged": why (journal missing, or damaged where) */
};
/*
 * List scans under root (newest first by id), at most max; returns the
 * count. Reads each journal (read-only replay). A scan folder (one with a
 * plan.json) whose journal is missing or damaged in the middle is listed as
 * "damaged" with the reason in problem: it is never resumed on its own,
 * and nothing of it is changed, until the operator acts.
 */
size_t spool_list(const char *root, struct spool_scan *out, size_t max);
/*
 * The calibration runs under <root>/references/<plan>/ the same way: id is
 * the calibration's id from its journal, plan the folder's name, state
 * "done" (references.json written), "aborted" or "unfinished" (resumable:
 * the next `scan.calibrate` of the same plan, or a restart, resumes it).
 */
size_t spool_list_calibrations(const char *root, struct spool_scan *out, size_t max);

#endif
