/*
 * fitio — the fitting stages' result files in a fit folder (DESIGN §3):
 *   alpha.exr     channels "A" (final alpha, float) and "S" (silhouette 0/1)
 *   fg.exr        "R", "G", "B": premultiplied foreground of the alpha stage
 *   envmatte.exr  the EM_CHANNELS of workers/em_format.h plus "block" (1 in the
 *                 8x8 blocks that were fitted, workers/em_run.h, the block
 *                 index; the other blocks are all zero and compress to a few
 *                 bytes, and fitio_read_envmatte gives their pixels as
 *                 without data: no lobe, Du = Dv = -1, F = 0, not D = (0, 0))
 *   envmatte.json the monitor size, the sweeps and options used, the counts
 *                 (with "edge_lobes": the lobes cut by the monitor's edge and
 *                 those mostly off it, workers/em_format.h em_lobe_share_on)
 *   envmatte-bottom.exr, envmatte-bottom.json  the same for the sweeps shown
 *                 on the bottom monitor (workers/em_run.h em_run_monitor;
 *                 lobe centres in bottom-monitor pixels, as that monitor
 *                 stood at the viewpoint's turntable angle), present when the
 *                 capture set has such sweeps (lib/plan.h "monitors")
 *   pca.bin       workers/pca_model.h, format in workers/pca-format.md
 * EXR files are tiled (64 x 64), float, ZIP, written atomically, and open in
 * exrheader / OpenImageIO. Readers check the channels and sizes they need and
 * name the file and what is wrong.
 */
#ifndef VT_FITIO_H
#define VT_FITIO_H

#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "workers/alpha.h"
#include "workers/em_format.h"

struct em_opts;                 /* workers/envmatte.h */
struct em_stats;                /* workers/em_run.h */

int fitio_write_alpha(const char *dir, const struct alpha_result *res, struct vt_err *err);
/* alpha.exr as W x H x 2 (A, S). */
int fitio_read_alpha(const char *path, struct vt_image *alpha, struct vt_err *err);
/*
 * The same, also for a matte with "A" alone (written by another tool): then
 * S = A > s_from_a (the renderer passes ALPHA_T_DEFAULT, the alpha stage's
 * silhouette threshold).
 */
int fitio_read_alpha_or_a(const char *path, float s_from_a, struct vt_image *alpha,
			  struct vt_err *err);

/*
 * What envmatte.json records. Writing: opts and stats are the run's (borrowed
 * for the call; without both no envmatte.json is written). Reading fills
 * mon_w and mon_h only (opts, stats NULL).
 */
struct fitio_em_meta {
	size_t mon_w, mon_h;            /* the fitted monitor, px */
	const struct em_opts *opts;     /* the fit's options */
	const struct em_stats *stats;   /* what the run did */
	double seconds;                 /* the whole run, s */
};

int fitio_write_envmatte(const char *dir, const struct vt_image *em,
			 const struct vt_image *block_used, const struct fitio_em_meta *meta,
			 struct vt_err *err);
/* envmatte.exr as W x H x EM_CHANNELS; meta from envmatte.json if present (else zeros). */
int fitio_read_envmatte(const char *dir, struct vt_image *em, struct fitio_em_meta *meta,
			struct vt_err *err);
/* The same under another file stem: name "envmatte-bottom" is the bottom monitor's matte. */
int fitio_write_envmatte_as(const char *dir, const char *name, const struct vt_image *em,
			    const struct vt_image *block_used, const struct fitio_em_meta *meta,
			    struct vt_err *err);
int fitio_read_envmatte_as(const char *dir, const char *name, struct vt_image *em,
			   struct fitio_em_meta *meta, struct vt_err *err);

#endif
