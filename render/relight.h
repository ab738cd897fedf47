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
 * The map is reduced to the lights: every texel of a coarse copy (height
 * <= RELIGHT_MAP_ROWS) within `cap` of its nearest light direction adds E dOmega to that
 * light's cell (cap = the median angle between neighbouring light directions,
 * at least 10 degrees: the cells tile the part of the sphere the arc
 * sampled, Omega_l). The weight of image j in channel c is then
 *   w_jc = E_cell_jc / (Lrad_jc Omega_j),
 * i.e. the image is rescaled from "lit by the lamp" to "lit by that patch of
 * the environment", and C' = sum_j w_j R_j = pca_relight(w) (eq. 6).
 * The tent: a cell's texel is not given whole to its nearest lamp (the box,
 * RELIGHT_BOX: R taken constant over each cell, a first-order quadrature of
 * the integral of R E) but shared between the lamps around it by bilinear
 * weights in (arc rotation, lamp elevation) (make_tent in relight.c): the
 * quadrature of a reflectance smooth in direction is second order
 * (test_render/test_relight_tent_order: the largest error of a smooth R lit
 * by one texel 7.1 / 2.1 / 0.58 % at lamps 35 / 17.5 / 8.75 deg apart,
 * against the box's 24 / 15 / 8.9 %). The cells themselves (which texels
 * are Omega_l) are unchanged; beyond the first and last lamp row, and
 * across the part of the circle the arc did not turn through, a texel goes
 * to the nearer end. Lamps that form no rows (two lights at one elevation)
 * keep the box. Cost: 4 weights per texel instead of 1 and the same single
 * pca_relight; with the 64-row level (RELIGHT_MAP_ROWS) relight_view took
 * 0.94 against 0.74 ms of CPU per view (the demo scan's 72 views, park, cells
 * shared per position as render.c does). Measured with bench_render --judge
 * --quick (see RELIGHT_MAP_ROWS). Tried and left: a diffuse pixel's C' as
 * eq. 6 where the tent interpolates (between two rows and two rotations)
 * plus its cosine over the rest of the map, in place of the cosine over the
 * whole map (32 rows): render vs ceiling 24.926 / 23.156 -> 24.946 / 23.177
 * dB, but the foam 1 - 6 % darker and 18 of 20 maps within 10 % (lab, lobby
 * novel 0.885, 0.895).
 * With RELIGHT_SKIP_BACK, texels whose direction from the arc centre meets
 * the back monitor (as it stood for the capture) are left out of every
 * cell: those directions belong to the environment-matte term, and a cell
 * reaching over the monitor counted them twice (measured on the glass
 * sphere, camera 1, studio probe, 11 arc rotations: C' added 47 % of the
 * truth's light where the light cells hold 6 % of it).
 * RELIGHT_SKIP_BOTTOM does the same for the bottom monitor (where it stood
 * at the viewpoint's turntable angle), for models with bottom-monitor mattes.
 *
 * Workload: once per viewpoint per environment map (and turntable angle):
 * 8192 texels x 44 lights (the cells, shared by a position's views) and x 4
 * (the weights), then one pca_relight.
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
 * many rows (render/envmap.h). With the box, 32 rows (5.6 deg texels) moved a cell's edge by
 * up to half a texel against render/coverage's labels, but measured
 * (bench_render --diag, 8 positions, park/night/studio, views 0 and 6), 128
 * rows traded the beer's foam 0.686/0.958/0.897/0.837/0.850/1.131 ->
 * 0.689/0.962/0.917/0.852/0.893/1.156 of the truth (beer mean PSNR 27.24 /
 * 26.85 -> 27.28 / 26.83 dB) for the glass sphere's 28.90 / 26.88 -> 28.26 /
 * 26.55 dB: a sharper cell hands a point source (night's lamps, studio's
 * boxes) whole to its nearest lamp, whose highlight on glass is in the wrong
 * place. The cells' own sampling is the limit (bench_lightcells: the foam's
 * light varies 2x within a 15-deg-row cell), not their texels. With the tent
 * the point source is shared between the lamps around it, and 64 rows (2.8
 * deg texels) are better than 32 for every scene: bench_render --judge
 * --quick --scene S (80x60, 4 positions; the four scenes in 20 maps; means of
 * the scene x map rows), render vs ceiling captured / novel dB, mean over the
 * scenes: box 32 rows (before) 24.918 / 23.148, tent 32 rows 24.926 / 23.156,
 * box 64 rows 24.956 / 23.163, tent 64 rows 24.992 / 23.172 (beer 24.912 /
 * 22.233 -> 25.010 / 22.258, glass sphere 24.236 / 22.601 -> 24.335 / 22.644,
 * wine glass 24.315 / 23.879 -> 24.379 / 23.880, mug 26.211 / 23.879 -> 26.242
 * / 23.906; the foam within 10 % of the truth in 20 of 20 maps, as before);
 * tent 128 rows: beer 25.026 / 22.259, glass sphere 24.346 / 22.649, for 4x
 * the texels. The level's texels are not the pyramid's (whose filter blurs a
 * small sun over the neighbouring texels, and so over more lamps and across
 * a cell's edge) but level 0 averaged over each of them by solid angle
 * (cell_map in relight.c, once per map): tent 64 rows 24.992 / 23.172 ->
 * 25.004 / 23.175 dB, no scene or column lower (beer 25.032 / 22.261, glass
 * sphere 24.353 / 22.650, wine glass 24.384 / 23.881, mug 26.248 / 23.906;
 * foam 20 of 20). Cost of a frame whose map or turntable angle changed (12
 * views of the demo scan, cells and tables made afresh, park 512 x 256):
 * 9.5 ms CPU with the box at 32 rows, 15.0 ms with all three.
 */
#define RELIGHT_MAP_ROWS 64
#define RELIGHT_SKIP_BACK 1u /* flags: leave the back monitor's directions to the matte term */
#define RELIGHT_SKIP_BOTTOM 2u /* the same for the bottom monitor (as it stood for the capture) */
#define RELIGHT_BOX 4u /* each texel of a cell to its lamp alone (eq. 6's box cells), not the tent */

/*
 * The cells of one set of light images at one pair of turntable angles: each
 * texel of the reduced map (RELIGHT_MAP_ROWS) the image whose cell holds it,
 * or -1. They do not depend on the map's values, so views of one turntable
 * position share them (render/render.c keeps one). Zeroed is empty.
 */
struct relight_cells {
	int32_t *cell;          /* w x h */
	int32_t *cell_out;      /* w x h: a texel in no cell (beyond the cap, not on a monitor
				 * whose directions are left out): its nearest light, or -1 */
	int32_t *tent_j;        /* w x h x 4: a cell's texel's images under the tent (-1: none),
				 * or NULL: the box (RELIGHT_BOX, or lamps that form no rows) */
	float *tent_w;          /* w x h x 4: their weights (sum 1) */
	double *omega;          /* n: each image's lamp solid angle */
	int32_t *light;         /* n: the key */
	float *rotation;
	size_t n, w, h;
	double view_tt, render_tt;
	unsigned flags;
	double *none_g;         /* relight_view's Lambertian table of map none_env (0: none
				 * yet), lab frame; kept when the cells change */
	unsigned long long none_env;
	struct vt_image red;    /* the map reduced to the cells' size (cell_map), map red_env */
	unsigned long long red_env;
};

void relight_cells_free(struct relight_cells *c);

/*
 * relight_weights with a cache of the cells (NULL: none): computed when the
 * cache holds another key, reused otherwise.
 */
int relight_weights_cached(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
			   const struct env_map *env, double render_tt_deg, unsigned flags,
			   struct relight_cells *cache, double *w, struct vt_err *err);

/*
 * relight_weights_cached, and into w_out (NULL: not) the weights of the
 * directions no cell holds (beyond the cap: the "none" part of
 * render/coverage.h, the monitors' directions still left out when `flags`
 * says so), each texel given to its nearest light: the extrapolation a
 * smooth reflectance function allows (relight_smoothness).
 */
int relight_weights_split(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
			  const struct env_map *env, double render_tt_deg, unsigned flags,
			  struct relight_cells *cache, double *w, double *w_out, struct vt_err *err);

/* w (3 x pca->n_images, allocated by the caller): per image and channel. */
int relight_weights(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		    const struct env_map *env, double render_tt_deg, unsigned flags, double *w,
		    struct vt_err *err);

/*
 * C' of a viewpoint: W x H x 3 into out (allocated here); cache as
 * relight_weights_cached. smooth (NULL: none; else from relight_smoothness,
 * weight g and Lambertian vectors b per pixel): per pixel and channel
 * C' = (1 - g) (eq. 6) + g sum over the whole map of max(0, b . d) E(d) dOmega
 * (a lab-frame table over the normal's direction, once per map in the
 * cache). The renderer weights the pixel's lobes by 1 - g (render.c
 * rnd_blend_term): a diffuse pixel's monitor light is in that sum. Where smooth
 * holds a lobe (channels RELIGHT_LOBE_CHANNEL.., render/relight_lobe.h: a
 * pixel whose responses are concentrated) that lies in the cells as they
 * stand for this render, it takes eq. 6's place: (1 - q) (eq. 6) + q (the
 * lobe convolved with the map), before the Lambertian blend.
 */
int relight_view(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		 const struct env_map *env, double render_tt_deg, unsigned flags,
		 struct relight_cells *cache, const struct vt_image *smooth, struct vt_image *out,
		 struct vt_err *err);

/*
 * The tables of the map that c keeps across cells (relight_cells: the map
 * reduced to the cells' size, red, and the Lambertian table none_g) made
 * current for env, the table's nodes shared out between `threads` threads
 * (<= 0: par_threads()); nothing to do when they are current. The renderer
 * calls it before a frame's parallel loops when the map is new (render.c
 * prepare_relit), so that relight_view_begin, which makes them on one thread
 * under the relighting's lock otherwise, finds them made. The same numbers
 * on any number of threads.
 */
int relight_map_tables(const struct env_map *env, struct relight_cells *c, int threads);

/*
 * The Lambertian table of map im into g (3 x 24 x 13 doubles: node t = 24 p
 * + a at g[3 t .. 3 t + 2] is the lab direction at polar angle 15 p deg from
 * +z, poles included, and azimuth 15 a deg from +x): G_c(u) = sum over the
 * texels of max(0, u . d) E_c(d) dOmega, each node's sum over the texels row
 * by row. For the tests.
 */
int relight_none_table(const struct vt_image *im, int threads, double *g);

/*
 * relight_view in two parts, so that views can be relit in parallel over
 * one cache: relight_view_begin reads and updates the cache (c, not NULL:
 * the cells, the weights, the map's Lambertian table) and copies into j
 * what the rest reads of it; relight_view_finish then needs neither the
 * cache nor a lock (the PCA reconstruction and the per-pixel Lambertian
 * blend, most of the time; render/shade_point.c lazy_relit) and frees j.
 * The same numbers as relight_view. j is empty after an error of either.
 */
struct relight_job {
	const struct pca_model *pca;
	const struct env_map *env;
	const struct vt_image *smooth;
	struct mat3 to_lab;     /* capture frame to lab at the render's turntable angle */
	double *wt;             /* the weights (3 per image), then the map's Lambertian table */
	int32_t *cell;          /* w x h: the cells' copy (NULL: none) */
	size_t w, h, map_w, map_h;
};

int relight_view_begin(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		       const struct env_map *env, double render_tt_deg, unsigned flags,
		       struct relight_cells *c, const struct vt_image *smooth, struct relight_job *j,
		       struct vt_err *err);
int relight_view_finish(struct relight_job *j, struct vt_image *out, struct vt_err *err);
void relight_job_free(struct relight_job *j);

/*
 * Whether each pixel is diffuse, as the weight g of its Lambertian model
 * (relight_view), and that model (W x H x RELIGHT_SMOOTH_CHANNELS into out,
 * allocated here; channels RELIGHT_LOBE_CHANNEL.. the pixel's lobe,
 * render/relight_lobe.h rlobe_fit, with the noise max(PCA bound, PCA
 * achieved error) per unit lamp power: channel 0 g, 1 + 3c .. 3 + 3c the vector b_c = (rho_c /
 * pi) n of channel c, least squares on l_jc = b_c . l_j over the lights with
 * b_c . l_j > 0; g = 0 where the fit is ill-conditioned). g is the product
 * of the fit's R^2 against a constant response, with the noise taken out:
 * 1 - (sum (l - max(0, b.l))^2 - (n - 3) s^2) / (sum (l - mean l)^2 - (n - 1) s^2)
 * over every light and channel, clamped to [0, 1] and 0 where the light
 * images vary no more than their noise (s: the PCA's RMS bound per unit
 * lamp power, per image), and a ramp on the
 * participation ratio: with l_j
 * the pixel's luminance in light image j per unit lamp power (radiance x
 * solid angle), the participation ratio p = (sum l_j)^2 / (n sum l_j^2) (1:
 * every light alike; 1/n: one light), mapped linearly from 2/n (0: two lights
 * alike, a highlight between two lamps) to the ratio of a Lambertian pixel
 * facing the horizon where the arc sampled least (1; computed from these
 * lights: 0.19 for the demo's 4 x 11, against 0.02 - 0.05 for a highlight;
 * the beer's foam measured 0.19 - 0.39, bench_lightcells --smooth). Why: the cells cover only the directions the
 * arc sampled (Omega_l); the rest of the sphere (below the lowest lamp, the
 * back beside the monitor) is light the truth has and the model does not.
 * A diffuse or translucent pixel (the foam) sees many lights alike and its
 * reflectance varies slowly with direction, so its nearest lights stand for
 * those directions; a refracting or mirror pixel sees one or two (a
 * highlight), and what it would show from an unsampled direction is not
 * known, so it keeps C' as sampled (the coverage ceiling). Why a fitted
 * cosine over the whole map and not eq. 6's cells: within one cell the
 * cosine changes (a 20-degree cell: eq. 6 gave a plate -11 .. +6 %, and a sun
 * near a cell's edge lights a pixel its lamp lights but the sun does not, near
 * the terminator); and not the nearest light's value beyond the cells: across
 * the horizon a plate facing up gets nothing from below, where its lowest
 * lamps (15 deg up) still respond (+15 %). The fitted needle lobes of such a
 * pixel (the sweeps see a flat response) sampled the monitor at one point.
 * test_render/test_relight_diffuse_plate: within 3 % on a plate. Why R^2
 * and no threshold on the unexplained fraction: a clear glass sphere's pixels
 * see the lamps alike (light the rig scatters, seen through the glass) with
 * 20 - 50 % left unexplained, which a ramp from 10 to 50 % weighted up to
 * 0.9 and which took the imputed monitor light from them (1 - g); a cosine
 * explains none of a constant response (R^2 <= 0.07 over 90 % of the
 * sphere's pixels), and the beer's foam 0.9 - 0.95 (median, demo 80x60).
 */
#define RELIGHT_LOBE_CHANNEL 10 /* channels 10 .. 17: the pixel's lobe, render/relight_lobe.h */
/*
 * Channels 18 .. 21: a highlight over a smooth response (rlobe_spike): 1 +
 * the light image j it is in (0: none) and the spike in that image (RGB, the
 * image's units); the lobe channels then hold the highlight's lobe, and
 * relight_view gives C' eq. 6 less w_j times the spike, plus the lobe in the
 * map (the rest of the pixel's responses stay eq. 6's).
 */
#define RELIGHT_SPIKE_CHANNEL 18
/* Channel 22: 1 where no light image's response is above 3 noise sigmas (silent to every lamp). */
#define RELIGHT_SILENT_CHANNEL 22
#define RELIGHT_SMOOTH_CHANNELS (RELIGHT_SILENT_CHANNEL + 1)
int relight_smoothness(const struct rig *rig, const struct pca_model *pca, struct vt_image *out,
		       struct vt_err *err);

#endif
