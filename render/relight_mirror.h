/*
 * relight_mirror — the light arc's part of a pixel that no lamp lit: the
 * mirror reflection of the map off the hull's surface (issue 14).
 *
 * Why: the arc samples Omega_l at its lamps only (paper §4: 4 x 11), small
 * discs 15 - 25 degrees apart. A glass surface reflects one direction per
 * pixel, so most of its pixels see no lamp at all: their light images are
 * noise, and eq. 6 gives them nothing, while the truth shows the map's
 * light from between the lamps. Measured (bench_lightcells --classes, city,
 * the judge's 160x120 spools): of the glass sphere's specular pixels at p10
 * c5, 738 of 898 respond to no lamp and hold 95 of the truth's 120 (sums of
 * luminance; eq. 6 gives them 0.004); p0 c0 808 of 950; wine glass p10 c5
 * 1024 of 1543, p0 c0 871 of 1190; beer p10 c5 497 of 699. The light arc's
 * part was 4.09 of the glass sphere's 11.45 x 1e-3 squared error at captured
 * views and 6.09 of 12.41 at novel ones (bench_render --judge --judge-views,
 * apartment, bands, city).
 *
 * Model: where the viewpoints blended at a point say its pixel is silent
 * (relight.h RELIGHT_SILENT_CHANNEL: no light image above 3 noise sigmas;
 * their alpha-weighted share), the point reflects the eye's ray about the
 * hull's normal into r, and if r lies in Omega_l (render/coverage.h, as the
 * judge's ceiling counts it) C' gains F(cos i, eta) times the map around r,
 * spread by the reflection's change across the pixel (its neighbours'
 * normals) and by RMIRROR_DIR_SIGMA for the hull normal's own error. The
 * map is masked to Omega_l first (rmirror_map), so that the pyramid's blur
 * brings in no light of the monitors' directions or of unsampled ones.
 * Directions on the monitors stay the environment mattes'; directions the
 * rig never sampled stay dark, as for every other term. The eye's own ray is
 * reflected, so a novel view's highlight moves as it should, not as a blend
 * of the viewpoints' images.
 *
 * The index is a property of the material, a render option (rnd_opts.
 * mirror_eta, default RND_MIRROR_ETA: glass), not measured here. Tried and
 * left: fitting it to the lamp lobes of the pixels some lamp did light
 * (relight_lobe.h: a highlight's integral is F for a mirror), those within
 * 6 degrees of the hull's mirror direction: it gave 1.71 for the glass
 * sphere, 2.12 the wine glass, 1.93 the beer (the simulator's glass is 1.5),
 * because a one-lamp lobe's integral is the most light its silent
 * neighbours allow (rlobe_fit), an upper bound, and transmitted highlights
 * fall near the mirror direction too; the glass sphere on 6 maps
 * (RMIRROR_DIR_SIGMA's, at 3 degrees) went 26.30 / 26.17 dB (1.5) to 25.95 /
 * 25.82 (fitted). The refraction through the
 * hull into Omega_l (lobe_exit.h's path) made the light arc's part worse:
 * 3.50 -> 3.70 x 1e-3 at captured views (the far side bends a ray by its
 * normal's error twice, and most such rays met a monitor).
 *
 * Cost: per frame whose map or turntable angle changed, the map's labels
 * and a pyramid (render/coverage.h cov_label_map: a few ms for 512 x 256);
 * per silent pixel one cov_classify and one env_gauss.
 */
#ifndef VT_RELIGHT_MIRROR_H
#define VT_RELIGHT_MIRROR_H

#include <stdbool.h>

#include "lib/error.h"
#include "lib/vecmath.h"
#include "render/coverage.h"
#include "render/envmap.h"

/*
 * The reflected direction's error from the hull's normal (radians). On the
 * glass sphere's spool (6 maps: esplanade, bridge, park, city, night,
 * venice; render vs ceiling, captured / novel dB; main 26.14 / 25.99):
 * 0: 26.25 / 26.11 (bridge and esplanade lose 0.4 - 0.6: their point lights'
 * reflections land beside the truth's), 3 deg 26.30 / 26.17, 6 deg 26.36 /
 * 26.25, 9 deg 26.38 / 26.29, 12 deg 26.40 / 26.29: flat from 6 on, the
 * sharpest of those.
 */
#define RMIRROR_DIR_SIGMA (6 * VT_PI / 180)

/* Unpolarised Fresnel reflectance of a dielectric of index eta (from air) at incidence cosine ci (clamped to [0, 1]). */
double rmirror_fresnel(double ci, double eta);

/*
 * The map env with every direction outside cov's COV_LIGHTS black, as its own
 * pyramid into out (allocated here; env_free), from level 0 averaged down to
 * at least RMIRROR_MAP_ROWS rows (the term's lobes are RMIRROR_DIR_SIGMA wide
 * at least, 2 - 4 texels there). Measured on the glass sphere in park: the
 * whole map's pyramid, whose blur reaches the sun beside Omega_l, took the
 * novel views 38.24 -> 37.95 dB; masked 38.23.
 */
#define RMIRROR_MAP_ROWS 64
int rmirror_map(const struct env_map *env, const struct cov *cov, struct env_map *out, struct vt_err *err);

/*
 * The mirror light of a point with unit normal n seen along unit d (object
 * frame; n may face either way), in the masked map (rmirror_map's) whose lab
 * frame is to_lab of the object's: F(cos i, eta) times the map around the
 * reflected direction r at spread sigma (rad), into rgb; false (rgb 0) when r
 * is not in cov's COV_LIGHTS.
 */
bool rmirror_light(const struct env_map *masked, const struct cov *cov, const struct mat3 *to_lab, struct vec3 d,
		   struct vec3 n, double sigma, double eta, double rgb[3]);

#endif
