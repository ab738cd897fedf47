/*
 * render — the scanned object from any viewpoint in any environment map
 * (paper §6): opacity hull + per-viewpoint alpha mattes, environment mattes
 * and PCA reflectance blocks, interpolated by unstructured lumigraph weights.
 *
 * Reconstruction: the hull's surface points are RAY-CAST, not forward-
 * splatted. Every pixel's ray (one per pixel, through its centre) is
 * intersected with the points' splat disks (front-facing, radius from the
 * hull; a uniform grid of cells walked front to back), the nearest disk gives
 * the surface point and its visibility bits, and the normals of the disks
 * within one spacing behind it are averaged. Why not the paper's EWA splatting
 * with an A-buffer: (1) epipole consistency is exact: from a captured
 * viewpoint the surface point lies on the pixel's own ray, so it projects back
 * to that pixel's centre and the render reproduces the captured matte
 * exactly, where a splat footprint would blur it; (2) no hole filling or
 * footprint tuning as the eye moves in or out, any image size; (3) the per-
 * pixel work is what dominates anyway (paper §6: "most of the rendering time
 * is spent on computing the color for each point"), and a cell walk over ~30k
 * disks is cheap next to it; (4) edge anti-aliasing, the A-buffer's other
 * job, comes from the interpolated alpha mattes themselves. A pixel whose
 * centre just misses the hull but a neighbour's does not (a rim pixel) is
 * shaded at its centre ray's point at that neighbour's depth: alpha and C'
 * from the mattes and relit images there (they measure partial coverage), no
 * C'' (the point is not on a surface, so no lobe can be reprojected from it;
 * measured: with C'' the novel views lost up to 10 dB under a sun probe).
 *
 * Per surface point P with normal N (object frame), seen from eye E:
 *  - the k = 4 nearest visible viewpoints (visibility bit set, P inside their
 *    image) with ULR weights (render/ulr.h); P projected into each;
 *  - alpha: bilinear in each alpha matte, blended;
 *  - C' (reflectance, eq. 6): bilinear in each viewpoint's relit image
 *    (render/relight.h), blended; where those viewpoints' pixels saw no lamp
 *    at all, plus the mirror reflection of the eye's own ray off the hull
 *    into the light arc's directions between the lamps
 *    (render/relight_mirror.h, rnd_opts.mirror_eta);
 *  - C'' (environment matte, eq. 7), per monitor (back: envmatte.exr,
 *    bottom: envmatte-bottom.exr) and summed over the two: ONE blend, the k
 *    nearest visible viewpoints that have a matte (of either monitor), with
 *    their ULR weights (the paper interpolates the mattes of the few cameras
 *    that have them, §5.3, §6.4, with one w_i for every term); each
 *    monitor's term takes the lobes of those of them that swept it, with
 *    those weights. A viewpoint of the blend that did not sweep a monitor
 *    (camera 0 and the bottom one) has no measure of that monitor's light:
 *    its share is imputed from the monitor's term blended over the k nearest
 *    viewpoints that have its matte (ULR), per lobe class (reflective,
 *    transmissive): those views see each class's bundle with some amplitude
 *    on this monitor and some on the other; the view's own lobes of that
 *    class on the other monitor hold part of the bundle already, and it gets
 *    the rest, at most what those views put on this monitor (a bundle's
 *    strength, the light that passes the medium, changes slowly with the
 *    view; where it goes is what the view's own lobes say). Then, as
 *    before, no more than its own mattes leave of its pixel, alpha minus the
 *    amplitudes of its lobes on the other monitor (radiance is conserved: a
 *    pixel's lobes hold at most its alpha), the imputed lobes scaled down to
 *    fit, per channel, and times 1 - g of its pixel as a measured lobe is (a
 *    diffuse pixel's monitor light is in its Lambertian term,
 *    render/relight.h). Why per class: the cap alone let the beer's liquid
 *    at camera 0, whose transmissive back lobe of 0.27 holds all that passes
 *    the beer (the rest of alpha is absorbed), take the bottom lobes of
 *    cameras 4 and 5 on top (the bottom part 5-18x the truth's, demo scan and
 *    bench spools, p0 c0); the glass sphere's rim pixels, whose back lobes
 *    hold part of the bundle, keep the rest (with class presence alone, a
 *    view's lobe of that class shutting its imputation, they fell to 0.55x).
 *    Measured (bench_render --account-spool, README "Light accounting";
 *    cap alone -> this): beer demo scan p0 c0, bottom part / truth 7.1 ->
 *    2.1 (city), 21 -> 3.2 (apartment), render vs ceiling 21.9 -> 22.7,
 *    20.9 -> 23.3 dB; bench spools 80x60, 12 positions, beer, glass sphere,
 *    wine glass, mug x park, night, studio, sunset, sky, apartment x views
 *    0 2 6 7: bottom-part PSNR 52.0 -> 53.6 dB, render vs ceiling 25.49 ->
 *    25.54 (captured), 24.92 -> 24.94 dB (novel), beer +0.16 / +0.13 dB,
 *    the worst row -0.73 dB (wine glass, novel c0/c1, apartment: its bottom
 *    part 2.5x -> 1.0x the truth's, which had hidden a deficit elsewhere).
 *    Why imputed at all: blending each monitor over its own viewpoints handed
 *    the bottom light of cameras 4 and 5 (40 deg above) to camera 0 at full
 *    weight on top of what camera 0's own model already holds (beer demo
 *    scan, apartment, p0 c0: the bottom part 3.5x the truth's); imputing
 *    nothing lost the light a ball lens does bring from below to camera 0
 *    (glass sphere, p0 c0, apartment: 0.003x). test_render_bottom/
 *    test_bottom_blend.
 *    The measured lobes are blended in one go over both monitors
 *    (env_blend.h rnd_blend_joint): each monitor's lobes in their classes,
 *    but a transmissive lobe that some views of the blend hold on the back
 *    monitor and others on the bottom one (few on both) is one bundle, blended
 *    into one lobe between the two (the paper matches lobes by class, §6.4),
 *    each monitor's term getting the part of its light that monitor's lobes
 *    brought; and a transmissive lobe's direction is blended with linear
 *    precision over the views that hold it (env_blend.c direction_weights:
 *    their rays averaged with those weights give the eye's; no
 *    extrapolation past them). Why: one bundle that camera 0 (elevation 0)
 *    sees on the back monitor and cameras 4 and 5 (40, 50 deg) on the bottom
 *    one (through the beer's upright cylinder the exit elevation is minus
 *    the eye's) was two lobes, each at its own view's direction, and ULR's
 *    weights (0.78 on camera 0 for an eye at 15 deg) kept even one blended
 *    lobe near camera 0's: the sunset probe's sun, on the horizon, shone
 *    through the beer as a vertical line (demo orbit frames 19-22, C'' 14-94
 *    against the truth's 0.1-0.7, 8-17 dB). Measured on the demo scan (12
 *    positions, 24-frame orbit at 128x128, mean PSNR over the object box;
 *    per monitor -> this): sunset 24.26 -> 25.75 (frames 19-22: 16.9, 8.1,
 *    7.8, 15.1 -> 23.2, 11.3, 14.9, 23.9), bands 12.93 -> 14.11, sun-sky
 *    26.73 -> 27.10, park 29.72 -> 30.15 (worst frame 5.0 -> 15.6), studio
 *    26.75 -> 27.46, sunrise 27.03 -> 27.31, sky 25.30 -> 25.37, city
 *    22.66 -> 22.71. The quick judge (beer, 80x60, 4 positions 90 deg
 *    apart), captured / novel: 24.47 / 21.87 -> 24.64 / 21.81 dB (the one
 *    bundle alone: 24.70 / 21.99; the linear-precision directions cost the
 *    novel views there, lobby 24.55 -> 22.74, sky 22.72 -> 21.36: not yet
 *    understood). test_render_bottom/test_cross_monitor_bundle,
 *    test_window_direction.
 *    The lobes of the 4
 *    pixels around P's projection (bilinear weights, times the view's) are
 *    each reprojected from the monitor plane — the back monitor fixed in the
 *    lab, the bottom monitor where it stood at that viewpoint's turntable
 *    angle — into a direction
 *    from P (its centre; a transmissive lobe's from its exit point on the
 *    hull where the view's refraction explains it, render/lobe_exit.h) and
 *    two angular widths (its axes), classified
 *    reflective (angle to N <= 90 deg) or transmissive, both kept when
 *    both fall in one class (the stronger lobes of a class blended into one
 *    lobe, the weaker into another: keeping the stronger alone left 0.75-0.80
 *    of a two-lobe pixel's light, and merging the two into one lobe spread
 *    it over directions neither measured); a reflective lobe is carried from its viewpoint's
 *    ray to the eye's with the mirror ray: turned by the least rotation that
 *    takes the viewpoint's ray to P, reflected about N, to the eye's ray
 *    reflected, so it keeps its offset from the mirror direction (exact for a
 *    mirror whose normal the hull has; the identity from the viewpoint itself),
 *    and dropped when its centre then leaves its monitor (within the margin
 *    of the failed-fit test below), as those directions are C''s: no light
 *    counted twice. Transmissive lobes stay fixed in the object frame, as in
 *    the paper: through a thick refractor the exit direction turns by only a
 *    part of the view's turn (a ball lens of n = 1.5 near its axis: a third),
 *    and carrying them too cost the glass sphere's novel views 0.7 dB (beer:
 *    +0.6). Measured (tests/bench/bench_render, with the footprint floor):
 *    beer novel 26.6 -> 27.5 dB, the mug 30.05 / 31.18 -> 30.27 / 31.29 dB;
 *    like is blended with like: RGB amplitudes with
 *    the weights (a view without that class adds 0), centre directions
 *    linearly (weighted by amplitude), widths linearly, the frame (centre,
 *    major axis) by a weighted quaternion mean; the blended lobe is convolved
 *    with the prefiltered map in O(1) (render/envmap.h);
 *    C' leaves the directions of a monitor whose mattes the model has to C''
 *    (RELIGHT_SKIP_BACK, RELIGHT_SKIP_BOTTOM), so no light is counted twice;
 *  - C = alpha (C' + C'') + (1 - alpha) background, where the background is
 *    the map seen along the pixel's ray. The mattes are measured on partly
 *    covered pixels, so the fitted amplitudes and the light images already
 *    carry alpha: the renderer blends alpha C' and alpha C'' directly
 *    (premultiplied), which is the same formula without dividing by alpha.
 * Footprint floor: a camera pixel integrates over its footprint, so its lobe
 * on a monitor is at least as wide as the spread of the lobe centres over the
 * pixel. Before rendering, every valid lobe's covariance Sigma (monitor px)
 * is raised to at least F = J J^T / 12, J the change of the lobe centre per
 * image pixel (central differences to the nearest valid lobe centre of each
 * of the 4 neighbours in the same matte, one-sided where a neighbour has
 * none: a uniform box over the pixel), by Sigma' = Sigma + (F - Sigma)_+
 * (the positive part of the difference: the least widening that is >= both);
 * centres and amplitudes are kept. Where the fit resolved the lobe, Sigma
 * already holds the footprint and nothing changes; where it could not
 * (diffuse foam: the sweeps' responses are flat and the fit returns needles
 * of 0.05 px scattered over the monitor from pixel to pixel; a sharp lobe the
 * sweeps of sigma 16 px cannot narrow down), a needle sampled a few texels of
 * the map (sparkles, and the sun caught or missed) where the pixel averages
 * a region. Measured on the beer glass at 160x120 (tests/bench/bench_render):
 * captured p2 c4 park 31.7 -> 35.8 dB, novel c0/c1 park 29.7 -> 35.3 dB.
 * Lobes that cannot be physical are dropped as failed fits: an amplitude not
 * finite or above RND_MAX_AMPLITUDE in a channel (a lobe is the fraction of
 * the backdrop's light reaching the pixel: radiance is conserved, so about 1 at
 * most), a centre more than a quarter of the monitor off it, a width beyond
 * the monitor's diagonal.
 * Each lobe is then cut to its monitor (lobe_table.h rnd_lobe_on_monitor):
 * the fit models the sweeps' cut at the monitor's edges, so its amplitude
 * is the whole Gaussian's, but the data measured only the light from the
 * monitor; the renderer keeps that part (amplitude times the mass on the
 * monitor, the centre and widths its moments), the rest of the directions
 * being C's (relight.h). So a pixel whose bundle crosses the monitor's
 * edge is trusted for the part the monitor showed and no further: on a rig
 * whose bezel shows through the object (paper §5.3) the sweeps never light
 * the bezel, the fit's Gaussian past the edge is extrapolation, and the
 * view's blend share of C'' carries only its measured part (envmatte.json
 * "edge_lobes" counts such lobes per viewpoint, workers/em_format.h
 * em_lobe_share_on). And a partly covered pixel's lobe at its
 * straight-through point gives up 1 - alpha (lobe_table.c): the fit takes
 * the edge band's whole response (workers/em_run.h), the monitor seen past
 * the object included, which (1 - alpha) times the map along the ray below
 * counts already (bench_render --diag, white map, captured views, the
 * partly covered pixels' light against the truth's: glass sphere p0 c5
 * 1.30x -> 0.99x, beer p0 c0 1.22x -> 0.99x).
 * A pixel whose hull point the views call diffuse (relight_smoothness g) is
 * shaded deeper along its ray where the nearest views agree on its
 * Lambertian vector (render/depth_refine.h): the hull stands above a hollow
 * (the beer's foam 13 mm below its cap) and outside a round object between
 * turntable positions, and there the views' images of the point were of
 * different points of the object (double images).
 * A point no viewpoint sees (underneath the object) falls back to the k
 * nearest viewpoints it projects into, ignoring visibility (counted in
 * rnd_stats.unseen).
 *
 * Frames: the model is in the object frame; a render camera is given in the
 * lab frame with the turntable angle of the object, so a captured viewpoint is
 * (camera c, turntable_deg of its position) and the environment map stays in
 * the lab frame.
 *
 * Workload: a 512x512 orbit frame (build/bench/bench_frame --threads 1,
 * median CPU per frame, the map new each frame): beer demo scan (72
 * viewpoints, 19k pixels meet the hull) 0.18 s at the default fill, alternated
 * with the one-level fill's 0.20 s on a shared 2-core machine (session 15;
 * 0.16 s on a quiet one in session 14); CPU one thread or two alike. Where it goes
 * (beer demo scan of 12 positions, park, default fill: about 11,600 of
 * 19,300 pixels that meet the hull shaded; perf with frame pointers, shares
 * of a frame, the relit and cached rows together): C'' tap sets (lobes
 * reprojected and classified) 18 %, C'' lobes convolved with the map 17 %,
 * the view selection (ULR), alpha and C' lookups 12 %, the hull rays 10 %,
 * depth_refine 9 %, the lazy relighting of C' 9 %, C'' slot blending 7 %,
 * the final pass (rim pixels, output) 6 %, the map past the object 4 %, the
 * missing-matte imputation 4 %, the fill's passes 2 %. A filled pixel is
 * not free of the frame's rays, refine and relighting: at fill_tol 1 (2,900
 * pixels shaded) the frame is still about half of that of the default.
 * Session 16 (exact changes, the frames bit-identical): the relit images'
 * light cells kept across frames, the renderer at -O3, and smaller ones cut
 * the instructions a frame by a quarter (callgrind of bench_frame --frames 3:
 * relit 1.64 / 1.87 -> 1.24 / 1.40 G, the map unchanged 1.43 -> 1.15 G), but
 * CPU time only by about 12 % (0.203 -> 0.176 s relit, 0.194 -> 0.173 s
 * cached: medians of 12 runs alternated with the binary before, load 5 - 7
 * on the shared 2 cores). Now (perf, 40 frames with the model's load): the
 * hull rays 9 %, the map's bilinear lookups 9 %, acos of the lobes' widths
 * 4 - 7 %, the view selection 6 %, lobe classification 4 %.
 * Session 19, with carry_transmissive on (build/bench/bench_frame, 2
 * threads, medians of 5 runs alternated with main's binary, load 12 on the
 * shared 2 cores): CPU a frame relit 0.295 -> 0.190 s, cached 0.263 ->
 * 0.183 s. Half of main's frame was a carried lobe's mass on its monitor
 * (env_blend.c mass_on_monitor: a Simpson sum of 65 nodes, now in closed
 * form, lobe_table.h rnd_lobe_mass_round); then the relit lobes read at the
 * coarsest level fine enough (relight_lobe.c lobe_convolve), ULR's angles
 * without atan2 (ulr.c), slot_light's per-view work once per blend
 * (env_blend.c). Where a frame's instructions go now (callgrind of the
 * frame's parallel loops, 2 frames x 2 rows, 4.75 G): C'' 52 % (the joint
 * blend 30 %, the missing matte's imputation 22 %; within them the tap sets
 * 18 %, env_gauss 15 % of which bilinear lookups 10 %, slot blending 7 %),
 * the hull rays 19 % (ray_cast 7 %, depth_refine 10 %), the view selection,
 * alpha and C' lookups 15 %, the final pass and the map past the object
 * 7.5 %, the lazy relighting 6 % (12 % of a frame whose map is new; it runs
 * under one mutex, so one thread relights while the other may wait).
 * Session 20 (exact changes, the frames bit-identical): the hull rays cross
 * empty cells a cube at a time (raycast.c; a centre ray walked 41 cells,
 * 4 of them holding a disk) and the views are relit in parallel (the cache's
 * part of relight_view under the lock, the PCA reconstruction outside it).
 * Where a frame's CPU goes (perf with frame pointers, bench_frame --repeat
 * 8, the frame's loops only, both rows): C'' 50 % (lobes classified 19 %,
 * through the map 13 %, slot blending 14 %, lobe frames 4 %), the hull rays
 * 12.5 % and depth_refine 11 %, the view selection with alpha and C'
 * lookups 12 %, the map past the object 5 %, the relighting 3 %.
 */
#ifndef VT_RENDER_H
#define VT_RENDER_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "render/envmap.h"
#include "render/hull.h"
#include "render/model.h"
#include "workers/em_format.h"
#include "workers/pca_model.h"

#define RND_MAX_AMPLITUDE 2.0
#define RND_FILL_TOL 0.07
#define RND_BG_TOL 0.01
#define RND_MIRROR_ETA 1.5 /* rnd_opts.mirror_eta: glass (render/relight_mirror.h) */
#define RND_FILL_FLOOR 0.5

enum { RND_TERM_ENVMATTE = 1, RND_TERM_REFLECT = 2, RND_TERM_ALL = 3 };

/*
 * The terms of a rendered pixel, for light accounting (rnd_opts.term_out):
 * alpha C'' from the back monitor's mattes, alpha C'' from the bottom
 * monitor's, alpha C' (eq. 6), and (1 - alpha) times the map along the
 * pixel's ray. They sum to the rendered pixel.
 */
enum { RND_OUT_EM_BACK, RND_OUT_EM_BOTTOM, RND_OUT_REFLECT, RND_OUT_BACKGROUND, RND_N_OUT };

struct rnd_opts {
	int terms;                      /* RND_TERM_* mask (default all) */
	unsigned em_monitors;           /* C'': the mattes of these monitors, bit 1 << RIG_BACK,
					 * 1 << RIG_BOTTOM (default, and 0: both) */
	size_t k;                       /* nearest viewpoints (default 4) */
	int threads;                    /* 0: par_threads() */
	struct vt_image *term_out;      /* NULL, or: allocated by rnd_render, W x H x 3 RND_N_OUT,
					 * channels 3 t .. 3 t + 2 term t (RND_OUT_*), caller
					 * frees (img_free); terms left out by `terms` are 0 */
	double fill_tol;                /* a pixel between shaded pixels whose terms agree within
					 * this (rnd_fill_agree) takes their interpolation, on
					 * grids of 4 then 2 pixels (render.c shade_fill; default
					 * RND_FILL_TOL, 0: every pixel shaded) */
	double bg_tol;                  /* the map past the object, where no pixel of the box is
					 * near: looked up along each row with the uv of pixels
					 * between every 16th taken on the line between them,
					 * within this many texels (envmap.h env_lookup_run;
					 * default RND_BG_TOL, 0: every pixel's own lookup; the
					 * default against 0 on 512x512 orbits, bench_frame
					 * --compare: >= 99 dB over the object's box in park, city,
					 * sunset, bands; the judge's glass-sphere and beer rows
					 * and maps as with 0 to 0.01 dB) */
	bool no_rim_lobes;              /* rim pixels without their neighbour's C'' (render.c
					 * rim_lobes), for before/after comparisons */
	double mirror_eta;              /* the light arc's directions between its lamps at a point no
					 * lamp lit: its mirror reflection off the hull, Fresnel at
					 * this index (render/relight_mirror.h; default
					 * RND_MIRROR_ETA, glass; <= 1: no such term) */
	bool no_depth_refine;           /* shade at the hull's first hit, not at the depth where
					 * the views agree on a diffuse point (render/depth_refine.h),
					 * for before/after comparisons */
	bool per_monitor_lobes;         /* transmissive lobes blended per monitor, not across the
					 * two (env_blend.h rnd_blend_joint), for before/after
					 * comparisons */
	bool carry_transmissive;        /* a transmissive lobe's direction blended with linear
					 * precision as without, then turned by the least
					 * rotation that takes the views' rays (averaged as the
					 * direction was) towards the eye's: what of the eye's
					 * ray the views do not span is carried, but only where
					 * the lobe follows its ray (its deviation from the views'
					 * ray along the turn is less than the turn: env_blend.c
					 * window_turn; thick glass or an internal reflection
					 * keeps its direction), by the bundle's gain along the
					 * turn fitted over the views that hold it (turn_gain: a
					 * window 1, a ball lens near its axis a third, one view
					 * a window's), and a carried lobe keeps its monitors'
					 * light only as far as it stays on them where the eye
					 * is. The imputation of a missing matte blends and turns
					 * as the eye's blend does, so a view whose back matte
					 * holds no lobes renders as one without a matte
					 * (test_render_bottom/test_bottom_blend: C'' 0.268 both;
					 * 0.252 against 0.276 when only the eye's blend turned).
					 * On by default since the lobes' directions and widths
					 * near a monitor are taken as render/lobe_exit.h says
					 * (rnd_exit_from, rnd_exit_widths): the judge (render vs
					 * ceiling, captured / novel, off -> on, the same spools
					 * and binary) glass sphere 28.50 / 27.63 -> 28.56 /
					 * 27.68 (venice novel -0.20; bands +0.81 / +0.52), beer
					 * 28.12 / 26.71 -> 28.20 / 26.88 (apartment -0.19 /
					 * -0.26), wine glass 27.23 / 26.51 -> 27.54 / 27.23
					 * (lobby novel -0.28; apartment, bands, dawn, hall novel
					 * +2.1 .. +2.5), mug 29.86 / 28.36 either way: no other
					 * scene x map pair loses more than 0.2 dB (before those
					 * changes five did). Demo orbit (24 frames, 128x128,
					 * PSNR over the object box) off -> on: bands 14.24 ->
					 * 15.20 dB, city 23.18 -> 23.17, sunset 24.47 -> 25.14.
					 * scanrender --no-carry-transmissive: off */
};

void rnd_opts_default(struct rnd_opts *o);

/*
 * The fill's test (rnd_opts.fill_tol): whether n shaded pixels agree within
 * tol, v[k] = { alpha, alpha (C' + C'') r, g, b } of pixel k: alpha within
 * tol, and each channel within tol times the larger of their brightest
 * channel and `floor` (render.c: RND_FILL_FLOOR times the frame's mean
 * brightest channel of its coarsest shaded pixels). The floor: in a dark
 * region a relative contrast is a small absolute one, which neither the eye
 * nor the PSNR sees. bench_frame on the beer demo scan against the exact
 * frame (park, city, sunset, bands; median pixels filled per frame of about
 * 19,300 that meet the hull, lowest PSNR over the object's box): the default
 * fill_tol 0.07 with the floor and the 4-pixel level fills 7,408 / 7,740 /
 * 7,931 / 4,773 at 53.5 / 44.6 / 47.6 / 42.8 dB, the 2-pixel fill without
 * the floor (before) at 0.1 7,551 / 7,355 / 7,571 / 5,733 at 52.3 / 43.7 /
 * 45.9 / 42.7 dB and at 0.15 8,968 / 8,972 / 9,057 / 7,358 at 51.2 / 42.0 /
 * 44.0 / 42.1 dB; this one at 0.1 8,604 / 9,079 / 9,200 / 6,212 at 52.0 /
 * 43.3 / 45.6 / 42.0 dB. So as many pixels as before at a higher PSNR, or
 * more at the same. False for n <= 0 or tol <= 0.
 */
bool rnd_fill_agree(const double v[][4], int n, double tol, double floor);

struct rnd_stats {
	size_t object_pixels;           /* pixels shaded as the object: the ray met the
					 * hull, or a neighbour's did (rim pixels) */
	size_t unseen;                  /* of those hit, seen by no viewpoint (fallback) */
	size_t filled;                  /* of those hit, given their shaded neighbours'
					 * interpolation (fill_tol) */
	double seconds;                 /* wall, the whole call */
	double s_prepare;               /* of which: the lobes' floor and the views' Lambertian
					 * models (once per model) */
	double s_cast;                  /* the centre rays against the hull */
	double s_shade;                 /* the per-pixel terms, with the relit images (eq. 6) of
					 * the viewpoints the frame reads, relit as first needed */
};

/*
 * Render camera `cam` (lab frame, any size and intrinsics) with the object at
 * turntable angle tt_deg inside env. out (W x H x 3) and alpha (W x H x 1, may
 * be NULL) are allocated here. A camera inside the hull is -VT_ERANGE; a
 * camera that does not see the object renders the map alone (stats say 0
 * object pixels).
 */
int rnd_render(struct rnd_model *m, const struct env_map *env, const struct rig_camera *cam,
	       double tt_deg, const struct rnd_opts *o, struct vt_image *out,
	       struct vt_image *alpha, struct rnd_stats *stats, struct vt_err *err);

/*
 * The reference the renderer must reproduce at captured viewpoint v: per pixel
 * of that view whose ray meets the hull, alpha C' + alpha C'' + (1 - alpha) bg
 * from that view's own matte, relit image and lobes alone (no interpolation;
 * C'' needs the view to have an environment matte, else the term is left
 * out; rim pixels as in rnd_render, without C''); other pixels the background. Same sizes as rnd_render's outputs.
 */
int rnd_composite_view(struct rnd_model *m, const struct env_map *env, size_t v, double tt_deg,
		       int terms, struct vt_image *out, struct vt_image *alpha, struct vt_err *err);

/*
 * Lobe l of viewpoint v's matte on `monitor` (RIG_BACK, RIG_BOTTOM: the
 * monitor as it stood for v) seen from point p (object frame): the unit
 * direction to its centre (object frame) and its angular standard deviations
 * along its axes (radians, major >= minor). -VT_EMISSING if v has no such
 * monitor.
 */
int rnd_lobe_direction(const struct rnd_view *v, int monitor, const struct em_lobe *l,
		       struct vec3 p, struct vec3 *dir, double *s_major, double *s_minor);

/*
 * Raise every valid lobe of every view's mattes to at least its pixel's
 * footprint on the monitor (see the top of this header), in place, once per
 * matte (rnd_view.em_footprint; clear it after replacing a matte).
 * rnd_render and rnd_composite_view call it; idempotent.
 */
void rnd_model_floor_lobes(struct rnd_model *m, int threads);

/*
 * The direction (object frame) from which lobe l of viewpoint v's matte on
 * `monitor` lights point p (normal n) for an eye at `eye` (object frame), as
 * the renderer uses it: reflective lobes carried with the mirror ray, transmissive
 * ones as measured (*reflective says which). -VT_ERANGE when the carried lobe
 * leaves its monitor (the renderer drops it), -VT_EMISSING without that monitor.
 */
int rnd_lobe_carried(const struct rnd_view *v, int monitor, const struct em_lobe *l, struct vec3 p,
		     struct vec3 n, struct vec3 eye, struct vec3 *dir, bool *reflective);

/* A pinhole on a sphere around the turntable target (0, 0, 70): scansim's --orbit. */
void rnd_orbit_camera(double az_deg, double el_deg, double dist_mm, size_t w, size_t h,
		      double fov_deg, struct rig_camera *cam);

#endif
