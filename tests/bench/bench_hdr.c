/*
 * bench_hdr — the HDR merge and the exposure choice against scansim's true
 * radiance (issue 16).
 *
 * One turntable position of a plan (default etc/plans/paper.json) on named
 * scenes: every environment-matte and reflectance step's true radiance
 * (the transport's frame), exposed through scansim's sensor (shot and read
 * noise, quantisation, saturation) and merged
 *  - fixed: the plan's bracket, hat weights (the merge before issue 16);
 *  - fixed: the same exposures, inverse-variance weights (workers/hdr.h);
 *  - adaptive: the subset workers/exposure.h chooses from a metering
 *    capture, inverse-variance weights. --meter position (default): the
 *    same step one turntable position before (traced too; its whole
 *    bracket merged); --meter step: the previous capture of the same kind
 *    at this position (same sweep direction and monitor: the neighbouring
 *    stripe; the same light one arc rotation before), the first of a kind
 *    taking the whole bracket.
 * Errors over the mask M of each frame: channels with truth >= 1 % of the
 * frame's brightest (the pixels that carry the pattern) and >= 1e-3 (150
 * electrons in 128 ms), below the shortest exposure's saturation (what no
 * bracket measures is left out), flagged ones included (the z-scores:
 * unflagged, truth below 80 % of the shortest exposure's saturation):
 *   rel RMS  = sqrt(mean(((L - T) / T)^2))   per-pixel relative error
 *   nRMSE    = sqrt(sum (L - T)^2 / sum T^2)  error relative to the signal
 *   z var    = mean((L - T)^2 / V)           1 when the reported variance is honest
 * and the rig's waits per position as the scan bench's denominator counts
 * them (tests/bench/bench_scan.sh: motion and settling, display latency,
 * lamp warm-up, every exposure; a rotation's first lamp warms up while the
 * arc turns), a step's exposure time being that of the
 * union of its (simulated) cameras' choices, which scannerd shoots.
 *
 * Usage: bench_hdr [--quick] [--scenes a,b] [--size WxH] [--cameras 0,4]
 *                  [--plan P] [--every N] [--rel-sd R] [--floor F] [--headroom H] [--seeds S]
 *                  [--vs-fixed X] [--mask-frac F] [--mask-min L]
 * --vs-fixed X: the chooser's bound is X times the whole bracket's merged sd at
 * every metered radiance (1: equal error by construction); --mask-frac,
 * --mask-min: the pixels that matter to it (0.01, 1e-3: the error's mask).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/cliarg.h"
#include "lib/image.h"
#include "lib/monoclock.h"
#include "lib/pattern.h"
#include "lib/plan.h"
#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/scene.h"
#include "tests/sim/sensor.h"
#include "tests/sim/transport.h"
#include "workers/exposure.h"
#include "workers/hdr.h"

enum { M_HAT, M_IV, M_AD, N_METHODS };
static const char *const method_name[N_METHODS] = { "fixed, hat", "fixed, inverse variance",
						     "adaptive, inverse variance" };
enum { K_BACK, K_BOTTOM, K_LIGHT, N_KINDS };
static const char *const kind_name[N_KINDS] = { "sweep back", "sweep bottom", "light" };

struct acc {
	double rel2, n, d2, t2, z2, nz;
	double exp_ms, frames;   /* exposure time summed over frames (one camera) */
	double nexp;
};

/* Radiance beyond which the z-scores are not counted: where the shortest exposure's
 * samples come near saturation, the merge sees a clipped distribution. */
static double z_limit, range_hi;

/*
 * The noise model's prediction at the truth: the merge of the noise-free DNs
 * reports, with hat weights, sum w_i^2 v_i / (sum w_i)^2 and, with inverse-
 * variance weights, 1 / sum(1 / v_i), the least variance of any unbiased
 * weighted mean of these exposures; v_i at the truth. Summed as (V / T^2)
 * over add_err's mask: the expected rel RMS^2 of each, and so the best ratio
 * the weights can reach at these exposures.
 */
struct pacc {
	double v2, n;
	double rt, nf; /* sum over frames of sqrt(frame's sum V / T^2), frames */
	double tlb;    /* sum over frames of the least exposure ms of any set matching V */
};
static struct pacc pred[2][3]; /* hat, inverse variance x kind, pooled over scenes */

/*
 * The least total exposure (ms) of any set of exposures that gives radiance
 * L a variance <= v: one exposure of that length does best (a sample's
 * information (k t)^2 / (k L t + r^2) is convex in t), and its variance
 * is at least shot + read noise (no quantisation, no saturation): a lower
 * bound for every exposure strategy.
 */
static double least_ms(const struct rig_camera *cam, double L, double v)
{
	double k = cam->e_per_radiance_ms, r = cam->noise.K_dn_per_e > 0 ? cam->noise.read_noise_e
									  : cam->read_noise_e;
	return (k * L + sqrt(k * k * L * L + 4 * v * k * k * r * r)) / (2 * v * k * k);
}

static void add_pred(struct pacc *a, const struct rig_camera *cam, const struct vt_image *T,
		     const struct vt_image *V)
{
	size_t np = T->width * T->height;
	double peak = 0, f = 0, lb = 0;
	for (size_t i = 0; i < np * 3; i++)
		peak = fmax(peak, T->data[i]);
	for (size_t i = 0; i < np * 3; i++) {
		double t = T->data[i];
		if (!(t >= 0.01 * peak) || !(t >= 1e-3) || t >= range_hi)
			continue;
		a->v2 += V->data[i] / (t * t);
		f += V->data[i] / (t * t);
		if (V->data[i] > 0)
			lb = fmax(lb, least_ms(cam, t, V->data[i]));
		a->n++;
	}
	a->rt += sqrt(f);
	a->tlb += lb;
	a->nf++;
}

static void add_err(struct acc *a, const struct vt_image *T, const struct vt_image *L,
		    const struct vt_image *V, const struct vt_image *F)
{
	size_t np = T->width * T->height;
	double peak = 0;

	for (size_t i = 0; i < np * 3; i++)
		peak = fmax(peak, T->data[i]);
	for (size_t p = 0; p < np; p++) {
		/* flagged pixels count (a saturated one's error is what a fit would see), but
		 * not in the z-scores: their variance is a bound's */
		bool flagged = F && F->data[p] != 0;
		for (int c = 0; c < 3; c++) {
			double t = T->data[p * 3 + c], l = L->data[p * 3 + c];
			/* beyond what the shortest exposure measures (a lamp seen directly),
			 * or darker than 1e-3 (150 electrons in 128 ms): out of the range */
			if (!(t >= 0.01 * peak) || !(t >= 1e-3) || t >= range_hi)
				continue;
			a->rel2 += (l - t) * (l - t) / (t * t);
			a->n++;
			a->d2 += (l - t) * (l - t);
			a->t2 += t * t;
			if (V && V->data[p * 3 + c] > 0 && t < z_limit && !flagged) {
				a->z2 += (l - t) * (l - t) / V->data[p * 3 + c];
				a->nz++;
			}
		}
	}
}

struct shot_set {
	struct vt_image dn[PLAN_MAX_BRACKET];
	struct hdr_exposure ex[PLAN_MAX_BRACKET];
	size_t n;
};

static bool expose_noise = true; /* false: the noise-free DNs (the model's prediction) */

static int expose(const struct rig_camera *cam, const struct vt_image *T, const double *br,
		  size_t n, uint32_t mask, uint64_t seed, struct shot_set *s, struct vt_err *err)
{
	s->n = 0;
	for (size_t i = 0; i < n; i++) {
		if (!(mask >> i & 1))
			continue;
		/* the same exposure of the same frame gives the same noise in every method */
		struct sensor_shot sh = { .exposure_ms = br[i], .gain = 1, .noise = expose_noise,
					  .seed = rng_hash(seed, (uint64_t)i) };
		int rc = sensor_expose(cam, T, &sh, &s->dn[s->n], err);
		if (rc)
			return rc;
		s->ex[s->n] = (struct hdr_exposure){ &s->dn[s->n], br[i], 1 };
		s->n++;
	}
	return 0;
}

static void shots_free(struct shot_set *s)
{
	for (size_t i = 0; i < s->n; i++)
		img_free(&s->dn[i]);
	s->n = 0;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static double move_s(double d, double v, double a)
{
	d = fabs(d);
	if (d == 0)
		return 0;
	return d < v * v / a ? 2 * sqrt(d / a) : d / v + v / a;
}

int main(int argc, char **argv)
{
	const char *scenes = "glass-sphere,beer,mug,wine-glass", *plan_path = "etc/plans/paper.json";
	const char *cams = "0,4";
	size_t W = 640, H = 480;
	int every = 1, seeds = 1;
	bool meter_pos = true; /* meter from the same step one position before, else the last step of the kind */
	struct expo_target tgt = { .rel_sd = 0.01, .floor_frac = 1, .headroom = 2 };
	struct vt_err err = { "" };
	struct rig rig0;
	struct plan plan;

	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		int rc = 0;
		if (!strcmp(a, "--quick")) {
			W = 320;
			H = 240;
			every = 5;
			scenes = "glass-sphere,mug";
			continue;
		}
		if (!v) {
			fprintf(stderr, "bench_hdr: %s needs a value\n", a);
			return 2;
		}
		i++;
		if (!strcmp(a, "--scenes"))
			scenes = v;
		else if (!strcmp(a, "--plan"))
			plan_path = v;
		else if (!strcmp(a, "--meter"))
			meter_pos = !strcmp(v, "position");
		else if (!strcmp(a, "--cameras"))
			cams = v;
		else if (!strcmp(a, "--size"))
			rc = cliarg_size(a, v, 16384, &W, &H, &err);
		else if (!strcmp(a, "--every"))
			rc = cliarg_int(a, v, 1, 1000, &every, &err);
		else if (!strcmp(a, "--seeds"))
			rc = cliarg_int(a, v, 1, 100, &seeds, &err);
		else if (!strcmp(a, "--rel-sd"))
			rc = cliarg_double(a, v, 1e-4, 1, &tgt.rel_sd, &err);
		else if (!strcmp(a, "--floor"))
			rc = cliarg_double(a, v, 0, 1, &tgt.floor_frac, &err);
		else if (!strcmp(a, "--headroom"))
			rc = cliarg_double(a, v, 1, 100, &tgt.headroom, &err);
		else if (!strcmp(a, "--vs-fixed"))
			rc = cliarg_double(a, v, 0, 100, &tgt.vs_fixed, &err);
		else if (!strcmp(a, "--mask-frac"))
			rc = cliarg_double(a, v, 0, 1, &tgt.mask_frac, &err);
		else if (!strcmp(a, "--mask-min"))
			rc = cliarg_double(a, v, 0, 1e3, &tgt.mask_min, &err);
		else {
			fprintf(stderr, "usage: bench_hdr [--quick] [--scenes a,b] [--size WxH] [--cameras 0,4] [--plan P] [--every N] [--rel-sd R] [--floor F] [--headroom H] [--vs-fixed X] [--mask-frac F] [--mask-min L] [--seeds S] [--meter position|step]\n");
			return 2;
		}
		if (rc) {
			fprintf(stderr, "bench_hdr: %s\n", err.msg);
			return 2;
		}
	}
	if (rig_load("etc/rig-sim.json", &rig0, &err) || plan_load(plan_path, &plan, &err)) {
		fprintf(stderr, "bench_hdr: %s\n", err.msg);
		return 1;
	}
	/* the steps in the plain order (lib/plan.h): every BENCH_EVERY-th the same as before */
	plan.between_sweeps = false;
	int cam_list[RIG_MAX_CAMERAS];
	size_t n_cams = 0;
	{
		char buf[128], *save = NULL;
		snprintf(buf, sizeof(buf), "%s", cams);
		for (char *t = strtok_r(buf, ",", &save); t && n_cams < RIG_MAX_CAMERAS;
		     t = strtok_r(NULL, ",", &save))
			cam_list[n_cams++] = atoi(t);
	}
	double br[PLAN_MAX_BRACKET], fixed_ms = 0;
	for (size_t i = 0; i < plan.n_bracket; i++)
		fixed_ms += br[i] = plan.bracket_us[i] / 1000;
	range_hi = rig_noise_full_scale_e(&rig0.cam[0], 1) / (rig0.cam[0].e_per_radiance_ms * br[0]);
	z_limit = 0.8 * rig_noise_full_scale_e(&rig0.cam[0], 1) /
		  (rig0.cam[0].e_per_radiance_ms * br[0]);
	double arcs[64];
	for (size_t k = 0; k < plan.rotations && k < 64; k++)
		arcs[k] = (double)k * plan.rotation_step_deg;

	printf("## HDR merge and exposure choice against scansim's true radiance\n\n");
	printf("plan %s, position 0, %zux%zu, cameras %s, every %d-th step, %d noise seed(s); "
	       "bracket", plan.name, W, H, cams, every, seeds);
	for (size_t i = 0; i < plan.n_bracket; i++)
		printf(" %g", br[i]);
	if (tgt.vs_fixed > 0)
		printf(" ms; adaptive target %g x the whole bracket's sd, pixels >= %g of the brightest "
		       "and >= %g, headroom %g\n\n", tgt.vs_fixed, tgt.mask_frac, tgt.mask_min,
		       tgt.headroom);
	else
		printf(" ms; adaptive target %g relative sd, floor %g of the RMS radiance, headroom %g\n\n",
		       tgt.rel_sd, tgt.floor_frac, tgt.headroom);

	/* per kind: the step's exposure time (max over its cameras), summed over steps */
	double kind_step_ms[N_METHODS][N_KINDS] = { { 0 } }, kind_steps[N_KINDS] = { 0 };
	struct acc tot[N_METHODS][N_KINDS];
	memset(tot, 0, sizeof(tot));
	char list[512], *save = NULL;
	snprintf(list, sizeof(list), "%s", scenes);
	printf("| scene | kind | method | frames | exposures/frame | exposure ms/frame | rel RMS | nRMSE | z var |\n");
	printf("|---|---|---|---:|---:|---:|---:|---:|---:|\n");
	for (char *sc = strtok_r(list, ",", &save); sc; sc = strtok_r(NULL, ",", &save)) {
		char path[256];
		struct scene *scene = NULL;
		struct transport tr[RIG_MAX_CAMERAS], trp[RIG_MAX_CAMERAS];
		struct rig rig = rig0;
		snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", sc);
		if (scene_load(path, &scene, &err)) {
			fprintf(stderr, "bench_hdr: %s\n", err.msg);
			return 1;
		}
		double t0 = mono_s();
		for (size_t c = 0; c < n_cams; c++) {
			struct tr_opts o = { .spp = 4, .spp_edge = 16, .seed = 1,
					     .n_arc = (int)plan.rotations, .arc_deg = arcs,
					     .object_present = true };
			if (rig_camera_resize(&rig.cam[cam_list[c]], W, H, &err) ||
			    tr_compute(&rig, scene, cam_list[c], plan.start_deg, &o, &tr[c], &err) ||
			    (meter_pos && tr_compute(&rig, scene, cam_list[c],
						     plan.start_deg - plan.step_deg, &o, &trp[c], &err))) {
				fprintf(stderr, "bench_hdr: %s\n", err.msg);
				return 1;
			}
		}
		fprintf(stderr, "bench_hdr: %s traced in %.1f s\n", sc, mono_s() - t0);
		struct acc a[N_METHODS][N_KINDS];
		memset(a, 0, sizeof(a));
		/* the last adaptive capture of each kind per camera: the metering */
		struct expo_meter meter[RIG_MAX_CAMERAS][6 + RIG_MAX_LIGHTS];
		bool have_meter[RIG_MAX_CAMERAS][6 + RIG_MAX_LIGHTS];
		memset(have_meter, 0, sizeof(have_meter));
		size_t nl = rig.n_lights * plan.rotations;
		float *levels = calloc(nl * 3, sizeof(float));
		size_t step_no = 0;
		for (size_t k = 0; k < plan.steps_per_position; k++) {
			struct plan_step st;
			if (plan_step(&plan, k, rig.mon[RIG_BACK].width_px, rig.mon[RIG_BACK].height_px,
				      rig.mon[RIG_BOTTOM].width_px, rig.mon[RIG_BOTTOM].height_px, &st))
				continue;
			if (st.stage == PLAN_ALPHA || !st.hdr)
				continue;
			int kind;
			size_t mkey; /* metering key: sweep direction x monitor, or light */
			if (st.stage == PLAN_REFLECTANCE) {
				kind = K_LIGHT;
				mkey = 6 + (size_t)st.light; /* the same light, one rotation before */
			} else {
				kind = st.image.monitor == RIG_BOTTOM ? K_BOTTOM : K_BACK;
				/* the sweep's direction: its file name's tag */
				mkey = (size_t)(kind == K_BOTTOM ? 3 : 0) +
				       (strstr(st.stem, "-v-") ? 1 : strstr(st.stem, "-d-") ? 2 : 0);
			}
			if (step_no++ % (size_t)every)
				continue;
			struct vt_image mon[2] = { { 0 } };
			if (pat_render(&st.back, rig.mon[RIG_BACK].width_px, rig.mon[RIG_BACK].height_px,
				       &mon[0], &err) ||
			    pat_render(&st.bottom, rig.mon[RIG_BOTTOM].width_px,
				       rig.mon[RIG_BOTTOM].height_px, &mon[1], &err)) {
				fprintf(stderr, "bench_hdr: %s\n", err.msg);
				return 1;
			}
			memset(levels, 0, nl * 3 * sizeof(float));
			if (st.light >= 0) {
				size_t slot = st.rotation * rig.n_lights + (size_t)st.light;
				for (int c = 0; c < 3; c++)
					levels[slot * 3 + c] = 1;
			}
			const struct vt_image *const monp[2] = { &mon[0], &mon[1] };
			double step_ms[N_METHODS] = { 0 };
			uint32_t step_mask = 0; /* adaptive: scannerd shoots the union of the cameras' choices */
			bool any = false;
			for (size_t c = 0; c < n_cams; c++) {
				int cam = cam_list[c];
				if (!plan_step_has_camera(&plan, &st, cam))
					continue;
				any = true;
				const struct rig_camera *rc = &rig.cam[cam];
				struct vt_image T = { 0 };
				img_alloc(&T, W, H, 3, NULL);
				tr_synthesize(&tr[c], monp, levels, &T, 0, NULL);
				for (int s = 0; s < seeds; s++) {
					uint64_t seed = rng_hash(rng_hash(rng_hash(7, (uint64_t)s), k),
								 (uint64_t)cam);
					struct shot_set ss;
					uint32_t all = (1u << plan.n_bracket) - 1, mask = all;
					if (meter_pos) {
						/* the previous position's capture of this step (its
						 * whole bracket, merged) is the metering */
						struct vt_image Tp = { 0 }, Lp = { 0 }, Vp = { 0 }, Fp = { 0 };
						img_alloc(&Tp, W, H, 3, NULL);
						tr_synthesize(&trp[c], monp, levels, &Tp, 0, NULL);
						if (expose(rc, &Tp, br, plan.n_bracket, all, ~seed, &ss, &err) ||
						    hdr_merge_var(rc, ss.ex, ss.n, NULL, &Lp, &Vp, &Fp, &err)) {
							fprintf(stderr, "bench_hdr: %s\n", err.msg);
							return 1;
						}
						expo_meter_image(&Lp, &Vp, &Fp, &meter[c][mkey]);
						have_meter[c][mkey] = true;
						shots_free(&ss);
						img_free(&Tp);
						img_free(&Lp);
						img_free(&Vp);
						img_free(&Fp);
					}
					if (have_meter[c][mkey])
						mask = expo_choose(rc, 1, br, plan.n_bracket,
								   &meter[c][mkey], &tgt, NULL);
					if (s == 0)
						step_mask |= mask;
					for (int m = 0; m < 2 && s == 0; m++) { /* the prediction */
						struct vt_image L = { 0 }, V = { 0 }, F = { 0 };
						struct hdr_opts o = { .weighting = m ? HDR_WEIGHT_VARIANCE
										     : HDR_WEIGHT_HAT };
						expose_noise = false;
						int erc = expose(rc, &T, br, plan.n_bracket, all, seed, &ss, &err);
						expose_noise = true;
						if (erc || hdr_merge_var(rc, ss.ex, ss.n, &o, &L, &V, &F, &err)) {
							fprintf(stderr, "bench_hdr: %s\n", err.msg);
							return 1;
						}
						add_pred(&pred[m][kind], rc, &T, &V);
						shots_free(&ss);
						img_free(&L);
						img_free(&V);
						img_free(&F);
					}
					for (int m = 0; m < N_METHODS; m++) {
						uint32_t mk = m == M_AD ? mask : all;
						struct vt_image L = { 0 }, V = { 0 }, F = { 0 };
						struct hdr_opts o = { .weighting = m == M_HAT
											? HDR_WEIGHT_HAT
											: HDR_WEIGHT_VARIANCE };
						if (expose(rc, &T, br, plan.n_bracket, mk, seed, &ss, &err) ||
						    hdr_merge_var(rc, ss.ex, ss.n, &o, &L, &V, &F, &err)) {
							fprintf(stderr, "bench_hdr: %s\n", err.msg);
							return 1;
						}
						add_err(&a[m][kind], &T, &L, &V, &F);
						double ms = 0;
						for (size_t i = 0; i < ss.n; i++)
							ms += ss.ex[i].exposure_ms;
						a[m][kind].exp_ms += ms;
						a[m][kind].nexp += (double)ss.n;
						a[m][kind].frames++;
						if (s == 0)
							step_ms[m] = fmax(step_ms[m], ms);
						if (m == M_AD && s == 0 && !meter_pos) {
							expo_meter_image(&L, &V, &F, &meter[c][mkey]);
							have_meter[c][mkey] = true;
						}
						shots_free(&ss);
						img_free(&L);
						img_free(&V);
						img_free(&F);
					}
				}
				img_free(&T);
			}
			if (any) {
				step_ms[M_AD] = 0;
				for (size_t i = 0; i < plan.n_bracket; i++)
					if (step_mask >> i & 1)
						step_ms[M_AD] += br[i];
				for (int m = 0; m < N_METHODS; m++)
					kind_step_ms[m][kind] += step_ms[m];
				kind_steps[kind]++;
			}
			img_free(&mon[0]);
			img_free(&mon[1]);
		}
		free(levels);
		for (int kd = 0; kd < N_KINDS; kd++)
			for (int m = 0; m < N_METHODS; m++) {
				struct acc *x = &a[m][kd];
				if (!x->frames)
					continue;
				printf("| %s | %s | %s | %.0f | %.2f | %.1f | %.4f | %.4f | %.3f |\n", sc,
				       kind_name[kd], method_name[m], x->frames, x->nexp / x->frames,
				       x->exp_ms / x->frames, sqrt(x->rel2 / x->n), sqrt(x->d2 / x->t2),
				       x->nz ? x->z2 / x->nz : 0);
				struct acc *t = &tot[m][kd];
				t->rel2 += x->rel2;
				t->n += x->n;
				t->d2 += x->d2;
				t->t2 += x->t2;
				t->z2 += x->z2;
				t->nz += x->nz;
				t->exp_ms += x->exp_ms;
				t->frames += x->frames;
				t->nexp += x->nexp;
			}
		fflush(stdout);
		for (size_t c = 0; c < n_cams; c++) {
			tr_free(&tr[c]);
			if (meter_pos)
				tr_free(&trp[c]);
		}
		scene_free(scene);
	}
	printf("\n### All scenes pooled\n\n");
	printf("| kind | method | exposure ms/frame | rel RMS | nRMSE | z var | rel RMS / fixed hat |\n");
	printf("|---|---|---:|---:|---:|---:|---:|\n");
	for (int kd = 0; kd < N_KINDS; kd++)
		for (int m = 0; m < N_METHODS; m++) {
			struct acc *t = &tot[m][kd], *h = &tot[M_HAT][kd];
			if (!t->frames)
				continue;
			printf("| %s | %s | %.1f | %.4f | %.4f | %.3f | %.3f |\n", kind_name[kd],
			       method_name[m], t->exp_ms / t->frames, sqrt(t->rel2 / t->n),
			       sqrt(t->d2 / t->t2), t->nz ? t->z2 / t->nz : 0,
			       sqrt(t->rel2 / t->n) / sqrt(h->rel2 / h->n));
		}

	printf("\n### What the weights can reach at these exposures (the noise model at the truth)\n\n");
	printf("Expected rel RMS from the merge's variance on the noise-free DNs (seed 0 frames): hat\n"
	       "sum w^2 v / (sum w)^2, inverse variance 1 / sum(1 / v) (the least of any unbiased\n"
	       "weighted mean of the same exposures); measured: the table above. It is also the\n"
	       "Cramer-Rao bound of any unbiased estimator from these samples to within the information\n"
	       "in the variance's own dependence on L, (dv/dL)^2 / 2v^2 against 1 / v: a relative\n"
	       "1 / (2 N_e), under 0.4 %% of the Fisher information at the >= 150 electrons of the mask.\n\n");
	printf("| kind | predicted hat | predicted inverse variance | predicted ratio | measured ratio | time share at equal pooled error | least ms per frame, every pixel at fixed variance |\n");
	printf("|---|---:|---:|---:|---:|---:|---:|\n");
	for (int kd = 0; kd < N_KINDS; kd++) {
		struct pacc *h = &pred[0][kd], *v = &pred[1][kd];
		struct acc *mh = &tot[M_HAT][kd], *mv = &tot[M_IV][kd];
		if (!h->n || !v->n || !mh->n || !mv->n)
			continue;
		double ph = sqrt(h->v2 / h->n), pv = sqrt(v->v2 / v->n);
		printf("| %s | %.4f | %.4f | %.3f | %.3f | %.3f | %.1f |\n", kind_name[kd], ph, pv, pv / ph,
		       sqrt(mv->rel2 / mv->n) / sqrt(mh->rel2 / mh->n),
		       v->rt * v->rt / (v->nf * v->v2), v->tlb / v->nf);
	}

	/* the merge's own speed: one W x H capture of the plan's bracket, median of 7 */
	{
		struct rig_camera cam = rig0.cam[0];
		struct vt_image T = { 0 };
		struct shot_set ss;
		double tm[2][7];
		rig_camera_resize(&cam, W, H, NULL);
		img_alloc(&T, W, H, 3, NULL);
		for (size_t i = 0; i < img_count(&T); i++) /* log-uniform 1e-3 .. 10 */
			T.data[i] = (float)pow(10, -3 + 4 * (double)((i * 2654435761u) % 1000) / 1000);
		if (expose(&cam, &T, br, plan.n_bracket, (1u << plan.n_bracket) - 1, 5, &ss, &err)) {
			fprintf(stderr, "bench_hdr: %s\n", err.msg);
			return 1;
		}
		for (int r = 0; r < 7; r++)
			for (int m = 0; m < 2; m++) {
				struct vt_image L = { 0 }, V = { 0 }, F = { 0 };
				struct hdr_opts o = { .weighting = m ? HDR_WEIGHT_VARIANCE : HDR_WEIGHT_HAT };
				double t0 = mono_s();
				hdr_merge_var(&cam, ss.ex, ss.n, &o, &L, m ? &V : NULL, &F, NULL);
				tm[m][r] = mono_s() - t0;
				img_free(&L);
				img_free(&V);
				img_free(&F);
			}
		for (int m = 0; m < 2; m++)
			qsort(tm[m], 7, sizeof(double), cmp_double);
		printf("\nmerge of one %zux%zu capture (%zu exposures), median of 7: hat %.1f ms, "
		       "inverse variance with its variance %.1f ms (%.2fx)\n", W, H, ss.n,
		       tm[0][3] * 1e3, tm[1][3] * 1e3, tm[1][3] / tm[0][3]);
		shots_free(&ss);
		img_free(&T);
	}

	/* the rig's waits per position, as bench_scan.sh counts them */
	const struct rig_turntable *ot = &rig0.object_tt, *lt = &rig0.light_tt;
	double lat = 0, warm = 0;
	for (size_t m = 0; m < rig0.n_monitors; m++)
		lat = fmax(lat, rig0.mon[m].latency_frames / rig0.mon[m].refresh_hz);
	printf("\n### Rig waits per position (%s; exposure per step: the union of the choices of "
	       "cameras %s, mean over the steps measured)\n\n", plan.name, cams);
	printf("| part | steps | fixed s | adaptive s |\n|---|---:|---:|---:|\n");
	double fixed_tot = 0, ad_tot = 0;
	double other = ot->settle_ms / 1000 + move_s(plan.step_deg, ot->max_speed_dps, ot->accel_dps2);
	/* alpha: single exposures, unchanged */
	double alpha_s = (double)plan.n_backdrops * (lat + plan.single_us / 1e6);
	other += alpha_s;
	size_t n_sweep[2] = { 0, 0 };
	for (size_t m = 0; m < 2; m++)
		for (size_t i = 0; i < plan.n_sweeps; i++)
			n_sweep[m] += plan.n_env_cameras[m] ? plan.sweep[i].count : 0;
	size_t n_light = plan.rotations * plan.n_lights;
	for (size_t l = 0; l < plan.n_lights; l++)
		warm += rig0.light[plan.light[l]].warmup_ms / 1000 / (double)plan.n_lights;
	double arc_move = move_s(plan.rotation_step_deg, lt->max_speed_dps, lt->accel_dps2) +
			  lt->settle_ms / 1000;
	double arc_s = (plan.rotations ? (double)(plan.rotations - 1) : 0) * arc_move + lat;
	/* the first lamp of each rotation after the first warms up while the arc turns
	 * (daemon/seq_rig.c seq_apply_step) */
	double hidden = plan.n_lights && plan.rotations
				? (double)(plan.rotations - 1) *
					  fmin(rig0.light[plan.light[0]].warmup_ms / 1000, arc_move)
				: 0;
	other += arc_s;
	const size_t n_of[N_KINDS] = { n_sweep[0], n_sweep[1], n_light };
	const double fixed_wait[N_KINDS] = { lat, lat, warm };
	for (int kd = 0; kd < N_KINDS; kd++) {
		if (!n_of[kd])
			continue;
		double fx_ms = fixed_ms, ad_ms = kind_steps[kd] ? kind_step_ms[M_AD][kd] / kind_steps[kd] : fixed_ms;
		double f = (double)n_of[kd] * (fixed_wait[kd] + fx_ms / 1000);
		double d = (double)n_of[kd] * (fixed_wait[kd] + ad_ms / 1000);
		if (kd == K_LIGHT) {
			f -= hidden;
			d -= hidden;
		}
		printf("| %s (%.1f vs %.1f ms exposure per step) | %zu | %.1f | %.1f |\n", kind_name[kd],
		       fx_ms, ad_ms, n_of[kd], f, d);
		fixed_tot += f;
		ad_tot += d;
	}
	printf("| motion, settling, alpha, arc, warm-ups outside steps | | %.1f | %.1f |\n", other, other);
	fixed_tot += other;
	ad_tot += other;
	printf("| **per position** | | **%.1f** | **%.1f** (%.1f %% less) |\n", fixed_tot, ad_tot,
	       100 * (1 - ad_tot / fixed_tot));
	printf("| **%zu positions, hours** (paper: 47.8 h) | | **%.2f** | **%.2f** |\n", plan.positions,
	       fixed_tot * (double)plan.positions / 3600, ad_tot * (double)plan.positions / 3600);
	return 0;
}
