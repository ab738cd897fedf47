/*
 * relight — the reflectance term C' (paper §6.1, eq. 6): a viewpoint's light
 * images, kept as PCA blocks (workers/pca_model.h), relit by a new environment map
 * reduced to the light positions, in coefficient space.
 *
 * Light image j of a viewpoint was lit by rig light L_j at arc rotation r_j:
 * a small sphere (radius r, distance d, solid angle Omega_j = 2 pi (1 -
 * sqrt(1 - (r/d)^2))) of radiance Lrad_j in direction l_j from the arc centre.
 * In the object frame that direction is R_z(-theta_view) l_j; rendered at
 * turntable angle theta, the environment is looked up at R_z(theta) of it.
 * The map is reduced to the lights: every texel of a coarse level (height
 * <= RELIGHT_MAP_ROWS) within `cap` of its nearest light direction adds E dOmega to that
 * light's cell (cap = the median angle between neighbouring light directions,
 * at least 10 degrees: the cells tile the part of the sphere the arc
 * sampled, Omega_l). The weight of image j in channel c is then
 *   w_jc = E_cell_jc / (Lrad_jc Omega_j),
 * i.e. the image is rescaled from "lit by the lamp" to "lit by that patch of
 * the environment", and C' = sum_j w_j R_j = pca_relight(w) (eq. 6).
 * With RELIGHT_SKIP_BACK, texels whose direction from the arc centre meets
 * the back monitor (as it stood for the capture) are left out of every
 * cell: those directions belong to the environment-matte term, and a cell
 * reaching over the monitor counted them twice (measured on the glass
 * sphere, camera 1, studio probe, 11 arc rotations: C' added 47 % of the
 * truth's light where the light cells hold 6 % of it).
 * RELIGHT_SKIP_BOTTOM does the same for the bottom monitor (where it stood
 * at the viewpoint's turntable angle), for models with bottom-monitor mattes.
 *
 * Workload: once per viewpoint per environment map (and turntable angle): a
 * few thousand texels x 44 lights, then one pca_relight.
 */
#ifndef VT_RELIGHT_H
#define VT_RELIGHT_H

#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "render/envmap.h"
#include "workers/pca_model.h"

/*
 * The map is reduced to the lights at its first pyramid level of at most this
 * many rows (render/envmap.h). 32 rows (5.6 deg texels) move a cell's edge by
 * up to half a texel against render/coverage's labels, but measured
 * (bench_render --diag, 8 positions, park/night/studio, views 0 and 6), 128
 * rows traded the beer's foam 0.686/0.958/0.897/0.837/0.850/1.131 ->
 * 0.689/0.962/0.917/0.852/0.893/1.156 of the truth (beer mean PSNR 27.24 /
 * 26.85 -> 27.28 / 26.83 dB) for the glass sphere's 28.90 / 26.88 -> 28.26 /
 * 26.55 dB: a sharper cell hands a point source (night's lamps, studio's
 * boxes) whole to its nearest lamp, whose highlight on glass is in the wrong
 * place. The cells' own sampling is the limit (bench_lightcells: the foam's
 * light varies 2x within a 15-deg-row cell), not their texels.
 */
#define RELIGHT_MAP_ROWS 32
#define RELIGHT_SKIP_BACK 1u /* flags: leave the back monitor's directions to the matte term */
#define RELIGHT_SKIP_BOTTOM 2u /* the same for the bottom monitor (as it stood for the capture) */

/*
 * The cells of one set of light images at one pair of turntable angles: each
 * texel of the reduced map (RELIGHT_MAP_ROWS) the image whose cell holds it,
 * or -1. They do not depend on the map's values, so views of one turntable
 * position share them (render/render.c keeps one). Zeroed is empty.
 */
struct relight_cells {
	int32_t *cell;          /* w x h */
	double *omega;          /* n: each image's lamp solid angle */
	int32_t *light;         /* n: the key */
	float *rotation;
	size_t n, w, h;
	double view_tt, render_tt;
	unsigned flags;
};

void relight_cells_free(struct relight_cells *c);

/*
 * relight_weights with a cache of the cells (NULL: none): computed when the
 * cache holds another key, reused otherwise.
 */
int relight_weights_cached(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
			   const struct env_map *env, double render_tt_deg, unsigned flags,
			   struct relight_cells *cache, double *w, struct vt_err *err);

/* w (3 x pca->n_images, allocated by the caller): per image and channel. */
int relight_weights(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		    const struct env_map *env, double render_tt_deg, unsigned flags, double *w,
		    struct vt_err *err);

/* C' of a viewpoint: W x H x 3 into out (allocated here); cache as relight_weights_cached. */
int relight_view(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		 const struct env_map *env, double render_tt_deg, unsigned flags,
		 struct relight_cells *cache, struct vt_image *out, struct vt_err *err);

#endif
