/*
 * render/lobe_exit — where a transmissive lobe's light leaves the object
 * (issue 14): the point of the hull whose ray to the lobe's centre on the
 * monitor is the light's last segment, so that the renderer can take the
 * lobe's direction from there instead of from the shaded point.
 *
 * Why: paper §6.2 reprojects a lobe from the surface point P, the direction
 * P -> m to the lobe's centre m on the monitor. Light through a solid bends
 * on its way in and out, so it leaves the hull at another point q, and
 * q -> m is its direction in the map. With a monitor 5 mm under the object
 * (the bottom one) P -> m is off by 10 - 12 deg on the glass sphere, and it
 * was the largest part of its error (session 16).
 *
 * How: the view's own pixel ray meets the hull at P (normal N). For a
 * refractive index eta the ray refracts into the hull at P, leaves it at q
 * (the hull's far side along the refracted ray) and refracts out along e.
 * The index the lobe says its path has is the eta whose e points best at
 * m. A view's index is the median of that over the transmissive lobes of a
 * ninth of its pixels (a material's index does not change from pixel to
 * pixel: a thin-walled glass, air inside, says about 1); each lobe then
 * takes its own index within RND_EXIT_ETA_SLACK of the view's, and its q
 * there if
 *   - q -> m points towards the monitor as P -> m does, and
 *   - the refraction explains the lobe better than P does: the angle of e
 *     to q -> m is less than the angle of P -> m to q -> m.
 * Otherwise (a path with internal reflections, a stem between the bowl and
 * the monitor) the lobe keeps P. On a straight path (index 1) q lies on
 * P -> m, and the direction is P's.
 *
 * Near a monitor the position says less than the refraction: the renderer
 * sees a lobe from rnd_exit_from's point, whose direction weighs q -> m and
 * the refracted e by the monitor's distance against the object's size, and
 * takes its widths from how the lobes' directions change across the pixel
 * (rnd_exit_widths), weighed the same way against the matte's Gaussian,
 * which also holds the pixel's footprint on the hull.
 * Judged with both (bench_render --judge --scene S, carry_transmissive
 * off, against the exit points alone, render vs ceiling, captured / novel):
 * glass sphere 28.34 / 27.41 -> 28.50 / 27.63 (no map loses 0.1 dB), beer
 * 27.96 / 26.68 -> 28.12 / 26.71 (sky +0.99, dawn +0.85 captured: the loss
 * the exit points had brought; bands -0.30 novel), wine glass 26.90 / 26.55
 * -> 27.23 / 26.51 (sunset +1.75, bridge +1.37 captured; sky -1.15, studio
 * -0.99 novel: sharper lobes show the views' disagreement at novel views
 * more plainly), the mug as before.
 *
 * Measured against the simulator's true paths (build/bench/bench_exit and
 * the session's scratch tool it came from: the judge's spools, 160x120, 12
 * positions, a third of them; the fitted lobe nearest each pure-refraction
 * path's monitor point; mean angle to the path's last segment, P's -> the
 * exit point's):
 *   glass sphere back 2.96 -> 1.11 deg, bottom 11.88 -> 5.79;
 *   beer back 2.03 -> 1.74, bottom 11.03 -> 9.69;
 *   wine glass back 1.02 -> 1.02, bottom 5.30 -> 5.40.
 * With the view's index for every lobe: 2.44 / 7.44, 1.94 / 10.63,
 * 1.02 / 5.30; with each lobe's index over the whole range: 1.27 / 5.77,
 * 1.80 / 10.01, 1.02 / 6.25.
 * Cost: about 20 casts against the hull per transmissive lobe, once per
 * matte (the lobe table, render/lobe_table.c), in parallel over views.
 * build/bench/bench_exit on the glass sphere's spool (the renderer's own
 * table): back 2.98 -> 1.14 deg, bottom 11.98 -> 5.81.
 * Judged (build/bench/bench_render --judge --scene S, against main before it
 * on the same spools; --no-exit-points renders as that did, the demo's
 * accounting table byte for byte: render vs ceiling, captured / novel dB,
 * 20 maps): glass sphere 27.09 / 26.44 -> 28.34 / 27.41, every map
 * better (bands +3.1 / +3.2, apartment, sun-sky, workshop +2); beer 28.02 /
 * 26.73 -> 27.96 / 26.68 (sky -0.97 captured, dawn and sunrise -0.5;
 * apartment +0.3 / +0.5, park +0.45 captured); wine glass 26.90 / 26.57 ->
 * 26.90 / 26.55 (no map beyond 0.1 dB); the mug as before. The demo's orbit
 * (beer, 96x72): bands 14.15 -> 14.22, city 23.17 -> 23.18, sunset 24.29 ->
 * 24.31 dB.
 */
#ifndef VT_RENDER_LOBE_EXIT_H
#define VT_RENDER_LOBE_EXIT_H

#include <stdbool.h>

#include "lib/vecmath.h"
#include "render/hull.h"
#include "render/lobe_table.h"
#include "render/raycast.h"

/* The range of refractive indices searched (air, water, glass, crystal). */
#define RND_EXIT_ETA_MIN 1.0
#define RND_EXIT_ETA_MAX 2.0
/*
 * How far a lobe's own index may stray from its view's: the hull's normals
 * are a few degrees off the object's, and an index near the material's takes
 * that up (the glass sphere's back lobes 2.44 -> 1.11 deg, against 1.27 with
 * the whole range, where the wine glass's bottom lobes lost 0.95 deg).
 */
#define RND_EXIT_ETA_SLACK 0.2

/*
 * The path of unit ray d that meets the hull at p (outward normal n) and
 * refracts with index eta: its exit point *q and the angle (radians) of its
 * refracted exit direction to q -> m, into *res. False when it reflects
 * totally or does not leave the hull.
 */
bool rnd_exit_at(const struct hull *h, const struct ray_grid *g, struct vec3 p, struct vec3 n, struct vec3 d,
		 double eta, struct vec3 m, struct vec3 *q, double *res);

/* The index in [lo, hi] whose path points best at m; false if none leaves the hull. */
bool rnd_exit_eta(const struct hull *h, const struct ray_grid *g, struct vec3 p, struct vec3 n, struct vec3 d,
		  struct vec3 m, double lo, double hi, double *eta);

/*
 * The exit point of the lobe at m for the view's index eta (the tests
 * above), into *q, and the refracted exit direction into *e (NULL: not
 * wanted); false: keep p.
 */
bool rnd_exit_point(const struct hull *h, const struct ray_grid *g, struct vec3 p, struct vec3 n, struct vec3 d,
		    double eta, struct vec3 m, struct vec3 *q, struct vec3 *e);

/* The object's size for rnd_exit_from: the radius of the hull's box (half its diagonal), mm. */
double rnd_exit_size(const struct hull *h);

/*
 * The point whence the renderer sees the lobe at m, exit point q and exit
 * direction e, for an object of that size (rnd_exit_size): at q's distance L
 * from m, on the direction that weighs q -> m and e by how much each says.
 * Paper §6.2 takes a position on the monitor for a direction, which holds
 * for a monitor far from the object; at a distance like the object's size
 * the hull's error in q (a fraction of the size) turns q -> m by as much as
 * the hull's error in its normals turns e. So e weighs size^2 / (size^2 +
 * L^2): a little for the back monitor (L about 10 sizes), about half for the
 * bottom one under an object as tall as it is wide. q itself when L is 0.
 */
struct vec3 rnd_exit_from(struct vec3 q, struct vec3 e, struct vec3 m, double size);

/*
 * The widths of table t's transmissive lobes (monitor frame fr; from[k]:
 * whence lobe k is seen, its exit point or the view's shaded point, x NaN
 * for a lobe that is not transmissive) from how their directions change
 * across the pixel. The spread of a pixel's light through a smooth solid is
 * the change of its direction over the pixel, while its matte's Gaussian
 * also holds where on the hull the pixel's rays leave, which a near monitor
 * turns into degrees. So the spread the neighbours' like lobes (the nearest
 * centre of each of the 4 neighbours) give weighs against the matte's as in
 * rnd_exit_from, and only where it is narrower (a neighbour on another path
 * says nothing of this one). The bottom monitor's lobes, RMS width against
 * the spread of 4 x 4 traced rays over the pixel (build/bench/bench_exit,
 * mean |difference|, deg): glass sphere 1.90 -> 0.81, beer 10.07 -> 3.85,
 * wine glass 9.14 -> 3.08; the back monitor's within 0.07.
 */
void rnd_exit_widths(struct rnd_lobe_table *t, const struct mon_frame *fr, const struct vec3 *from, double size);

#endif
