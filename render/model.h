/*
 * model — a scanned object as the renderer holds it (paper §5, §6; DESIGN §3):
 * every captured viewpoint's fit results (alpha matte, environment mattes of
 * the back and bottom monitors, PCA reflectance blocks), its camera and
 * monitors in the object frame, and the opacity hull with the ray-casting
 * grid over it, loaded from a spool (lib/spool_layout.h) or built from the
 * views' silhouettes. What is done with it: render/render.h.
 *
 * Workload: loaded once per spool (a few hundred viewpoints, seconds);
 * read-only while rendering, but for the relit images and the lobes' footprint
 * floor that render/render.h keeps current.
 */
#ifndef VT_RENDER_MODEL_H
#define VT_RENDER_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "render/envmap.h"
#include "render/hull.h"
#include "workers/pca_model.h"

struct ray_grid;
struct relight_cells;

/*
 * A matte's valid lobes (render/render.h lobe_ok) ready for reprojection:
 * centre and axes (scaled by their sigmas) on the monitor in the object
 * frame, mm. Built from the floored matte before rendering (render.c), so the
 * per-pixel work does not unpack and rebuild them for every tap.
 */
struct rnd_lobe {
	float a[3];             /* RGB amplitude, >= 0 */
	float m0[3], e1[3], e2[3];
	float q[3];             /* a transmissive lobe's exit point on the hull, whence its
				 * direction is taken (render/lobe_exit.h); NaN: none, the
				 * shaded point's */
};

struct rnd_lobe_table {
	const float *src;       /* the matte's pixels it was built from (NULL: none) */
	size_t w, h;
	uint32_t *first;        /* w h + 1: pixel i's lobes are lobe[first[i] .. first[i + 1]) */
	struct rnd_lobe *lobe;
};

/* One captured viewpoint's fit results. */
struct rnd_view {
	int32_t pos, camera;
	double turntable_deg;
	struct rig_camera cam;          /* object frame, the fit images' size */
	struct vt_image alpha;          /* W x H x 2: "A" alpha, "S" silhouette */
	struct vt_image em;             /* W x H x EM_CHANNELS, or empty (no matte) */
	bool has_pca;
	struct pca_model pca;
	struct vt_image relit;          /* C' for the current map, or empty */
	struct vt_image smooth;         /* W x H x 1: relight_smoothness of pca (computed with the
					 * first render of C' or C''), or empty */
	struct vec3 mon_origin, mon_u, mon_v; /* back monitor, object frame, mm */
	double mon_pitch_mm;
	double mon_w_px, mon_h_px;      /* back monitor size, monitor pixels */
	struct vt_image em_bottom;      /* W x H x EM_CHANNELS: the bottom monitor's matte
					 * (envmatte-bottom.exr), or empty */
	struct vec3 bot_origin, bot_u, bot_v; /* bottom monitor as it stood for this
					 * viewpoint (it turns with the table), object frame, mm */
	double bot_pitch_mm;
	double bot_w_px, bot_h_px;      /* bottom monitor size, monitor pixels (0: none) */
	bool em_footprint[2];           /* em (RIG_BACK), em_bottom (RIG_BOTTOM): lobes already
					 * raised to their pixels' footprints (rnd_model_floor_lobes) */
	struct rnd_lobe_table lobes[2]; /* em, em_bottom as rnd_lobe (render.c keeps it current) */
};

struct rnd_model {
	struct rig rig;
	size_t n_views;
	struct rnd_view *view;          /* owned */
	struct hull hull;               /* owned (may be empty until loaded) */
	long *hull_to_view;             /* hull view index -> view index, -1 missing */
	size_t n_missing;               /* hull viewpoints without fit results */
	struct ray_grid *grid;          /* ray-casting cells (render/raycast.h) */
	double relit_tt_deg;            /* turntable angle the relit images are for */
	unsigned long long relit_env;   /* env_map id they are for (0: none) */
	struct relight_cells *relit_cells; /* n_relit_cells, or NULL: the relit images' light cells kept
					 * across frames, one per turntable angle, and the last the
					 * map's tables they share (render/shade.h lazy_relit) */
	size_t n_relit_cells;
	bool no_exit_points;            /* transmissive lobes seen from the shaded point, not from
					 * their exit points (render/lobe_exit.h), for before/after
					 * comparisons; set before the first render */
	bool no_extrapolation;          /* no Lambertian model for diffuse pixels (render/relight.h
					 * relight_smoothness): eq. 6 and the lobes alone, for
					 * before/after comparisons; clear relit_env after changing it */
	struct env_map mirror_map;      /* the map of mirror_env masked to Omega_l at mirror_tt
					 * (render/relight_mirror.h rmirror_map; the last frame's) */
	unsigned long long mirror_env;
	double mirror_tt;
};

/* p's projection into v's image (pixel units), and whether it falls inside the image. */
static inline bool rnd_view_project_in(const struct rnd_view *v, struct vec3 p, double *px, double *py)
{
	return rig_camera_project(&v->cam, p, px, py) && *px >= 0 && *py >= 0 && *px < (double)v->cam.width &&
	       *py < (double)v->cam.height;
}

/*
 * Load the fit results of every viewpoint of the spool's plan (DESIGN §3:
 * SPOOL/rig.json, SPOOL/plan.json, SPOOL/fit/p<pos>/c<cam>/alpha.exr, and when
 * present envmatte.exr and pca.bin). Viewpoints without alpha.exr are missing
 * (counted, skipped); none at all is an error. Does not load the hull.
 */
int rnd_model_load_views(const char *spool, struct rnd_model *m, struct vt_err *err);

/* Build the hull from the loaded views' silhouettes (hull_opts may be NULL). */
int rnd_model_build_hull(struct rnd_model *m, const struct hull_opts *o, struct vt_err *err);

/*
 * Attach a hull (moved into m; h is zeroed) and index it: hull viewpoints are
 * matched to loaded views by (position, camera); unmatched ones are missing.
 */
int rnd_model_set_hull(struct rnd_model *m, struct hull *h, struct vt_err *err);

/* Load views and SPOOL/model/hull.bin together. */
int rnd_model_load(const char *spool, struct rnd_model *m, struct vt_err *err);

void rnd_model_free(struct rnd_model *m);

/*
 * Path of SPOOL/model/hull.bin into buf: lib/spool_layout.h sl_path SL_HULL,
 * returning buf even when cut short.
 */
const char *rnd_hull_path(const char *spool, char *buf, size_t size);

/*
 * The monitor frames of v (mon_*, bot_*: object frame) from the rig at
 * v->turntable_deg: the back monitor fixed in the lab, the bottom one turning
 * with the table (rig.h on_turntable). Loading a spool sets them.
 */
void rnd_view_set_monitors(const struct rig *rig, struct rnd_view *v);

#endif
