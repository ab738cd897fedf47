/*
 * Unit tests of workers/envmatte + workers/em_solver on synthetic pixels whose
 * true transport is one or two known Gaussians on the monitor: the sweep
 * responses are synthesised exactly as the rig shows them (the stripe constant
 * per monitor pixel, the lobe's mass integrated over each pixel), independently
 * of the model in em_solver.
 */
#include "tests/unit/check.h"

#include <math.h>
#include <sys/stat.h>
#include <unistd.h>

#include "lib/capture_set.h"
#include "lib/exrio.h"
#include "lib/rng.h"
#include "workers/hdr.h"
#include "workers/em_solver.h"
#include "workers/em_run.h"
#include "workers/fitio.h"

#define MW 480
#define MH 270

struct tlobe {
	double a[3], u, v, smaj, smin, th;
};

static double phi(double z) { return 0.5 * erfc(-z * M_SQRT1_2); }

/* Mass of each monitor pixel of a unit lobe (exact erf products when axis
 * aligned; 8x8 midpoint sub-samples otherwise). */
static void lobe_mass(const struct tlobe *l, double *mass)
{
	double c = cos(l->th), s = sin(l->th);
	double a2 = l->smaj * l->smaj, b2 = l->smin * l->smin;
	double suu = a2 * c * c + b2 * s * s, svv = a2 * s * s + b2 * c * c, suv = (a2 - b2) * c * s;
	double det = suu * svv - suv * suv, iu = svv / det, iv = suu / det, iuv = -suv / det;
	double norm = 1 / (2 * M_PI * sqrt(det));
	bool aligned = fabs(suv) < 1e-12 * (suu + svv);
	double ext = 8 * l->smaj + 2;
	for (int j = 0; j < MH; j++)
		for (int i = 0; i < MW; i++) {
			double m = 0;
			if (fabs(i + 0.5 - l->u) > ext || fabs(j + 0.5 - l->v) > ext) {
				mass[j * MW + i] = 0;
				continue;
			}
			if (aligned) {
				double su = sqrt(suu), sv = sqrt(svv);
				m = (phi((i + 1 - l->u) / su) - phi((i - l->u) / su)) *
				    (phi((j + 1 - l->v) / sv) - phi((j - l->v) / sv));
			} else {
				for (int q = 0; q < 64; q++) {
					double x = i + ((q & 7) + 0.5) / 8 - l->u;
					double y = j + ((q >> 3) + 0.5) / 8 - l->v;
					m += exp(-0.5 * (iu * x * x + 2 * iuv * x * y + iv * y * y));
				}
				m *= norm / 64;
			}
			mass[j * MW + i] = m;
		}
}

struct tsweeps {
	size_t n;
	struct ems_sweep sw[400];
};

/* The plan's sweeps: nh horizontal, nv vertical, nd diagonal (and optionally anti-diagonal). */
static void make_sweeps(struct tsweeps *t, int nh, int nv, int nd, int nad, double sigma)
{
	t->n = 0;
	double r = M_SQRT1_2;
	struct { double du, dv; int cnt; double len; } g[4] = {
		{ 1, 0, nh, MW }, { 0, 1, nv, MH }, { r, r, nd, (MW + MH) * r },
		{ r, -r, nad, MW * r + MH * r },
	};
	for (int k = 0; k < 4; k++)
		for (int i = 0; i < g[k].cnt; i++) {
			struct ems_sweep *s = &t->sw[t->n++];
			s->du = g[k].du;
			s->dv = g[k].dv;
			s->offset_px = (i + 0.5) * g[k].len / g[k].cnt + (k == 3 ? -MH * r : 0);
			s->sigma2 = sigma * sigma;
			s->gain = 1;
		}
}

static double mass_buf[2][MW * MH];
static int nz_idx[2][MW * MH];

/* y[3k + c] = sum over lobes of a_c * sum_pix mass * stripe(pixel centre). */
static void synth(const struct tsweeps *t, const struct tlobe *l, int nl, float *y, double noise,
		  uint64_t seed)
{
	struct rng r;
	int nnz[2] = { 0, 0 };
	rng_seed(&r, seed);
	for (int i = 0; i < nl; i++) {
		lobe_mass(&l[i], mass_buf[i]);
		for (int p = 0; p < MW * MH; p++)
			if (mass_buf[i][p] > 1e-15)
				nz_idx[i][nnz[i]++] = p;
	}
	for (size_t k = 0; k < t->n; k++) {
		const struct ems_sweep *s = &t->sw[k];
		double resp[2] = { 0, 0 };
		for (int q = 0; q < nl; q++)
			for (int e = 0; e < nnz[q]; e++) {
				int p = nz_idx[q][e], i = p % MW, j = p / MW;
				double d = (i + 0.5) * s->du + (j + 0.5) * s->dv - s->offset_px;
				double pv = s->gain * exp(-d * d / (2 * s->sigma2));
				resp[q] += pv * mass_buf[q][p];
			}
		for (int c = 0; c < 3; c++) {
			double v = 0;
			for (int q = 0; q < nl; q++)
				v += l[q].a[c] * resp[q];
			y[3 * k + c] = (float)(v + noise * rng_normal(&r));
		}
	}
}

static struct em_sweepset ss;
static struct tsweeps plan;
static float ybuf[3 * 400];

static void setup(int nh, int nv, int nd, int nad, double sigma)
{
	struct vt_err err = { "" };
	em_sweepset_free(&ss);
	make_sweeps(&plan, nh, nv, nd, nad, sigma);
	int rc = em_sweepset_init(&ss, plan.sw, plan.n, MW, MH, &err);
	if (rc)
		printf("  sweepset: %s\n", err.msg);
}

static double try2_rel_ = -1; /* >= 0: override the default */

static int fit(const struct tlobe *l, int nl, double noise, struct em_fit *f)
{
	struct em_opts o;
	em_opts_default(&o);
	if (try2_rel_ >= 0)
		o.try2_rel = try2_rel_;
	synth(&plan, l, nl, ybuf, noise, 7);
	struct em_work *w = em_work_new(&ss);
	int rc = em_fit_pixel(&ss, &o, w, ybuf, f);
	em_work_free(w);
	return rc;
}

static bool fit_finite(const struct em_fit *f)
{
	if (!isfinite(f->residual))
		return false;
	for (int l = 0; l < EMS_MAX_LOBES; l++) {
		const struct em_lobe *lo = &f->lobe[l];
		double v[] = { lo->a[0], lo->a[1], lo->a[2], lo->u, lo->v, lo->sigma_major,
			       lo->sigma_minor, lo->theta };
		for (size_t i = 0; i < sizeof(v) / sizeof(v[0]); i++)
			if (!isfinite(v[i]))
				return false;
	}
	return true;
}

/* The analytic model against the exact pixel-integrated synthesis. */
static void test_model_exact(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe cases[] = {
		{ { 1, 1, 1 }, 200.5, 120.5, 0.2, 0.2, 0 },
		{ { 1, 1, 1 }, 230, 140, 150, 110, 0.2 },
		{ { 1, 1, 1 }, 2, 130, 6, 4, 0 },
		{ { 1, 1, 1 }, 150.5, 100.0, 5, 2, 0.6 },
		{ { 1, 1, 1 }, 240.0, 135.0, 40, 25, -0.3 },
	};
	for (size_t c = 0; c < 5; c++) {
		synth(&plan, &cases[c], 1, ybuf, 0, 1);
		double x[EMS_LOBE_PARAMS], pred[400], peak = 0, err = 0;
		struct em_lobe l = { { 0 }, cases[c].u, cases[c].v, cases[c].smaj, cases[c].smin,
				     cases[c].th };
		em_params_from_lobe(&l, 3, x);
		struct ems_problem p = { plan.n, plan.sw, NULL, NULL, MW, MH, c == 1 || c == 2, 0 };
		ems_predict(&p, 1, x, pred, NULL);
		for (size_t k = 0; k < plan.n; k++) {
			double yk = ybuf[3 * k] + ybuf[3 * k + 1] + ybuf[3 * k + 2];
			peak = fmax(peak, yk);
			err = fmax(err, fabs(pred[k] - yk));
		}
		if (!(err < 2e-3 * peak))
			printf("  case %zu: max error %.3g of peak %.3g\n", c, err, peak);
		CHECK(err < 2e-3 * peak);
	}
}

static void test_single_oriented(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe l = { { 0.8, 0.6, 0.3 }, 173.4, 91.2, 4.0, 1.5, 0.7 };
	struct em_fit f;
	CHECK_OK(fit(&l, 1, 0, &f));
	CHECK(f.count == 1);
	CHECK_NEAR(f.lobe[0].u, l.u, 0.05);
	CHECK_NEAR(f.lobe[0].v, l.v, 0.05);
	CHECK_NEAR(f.lobe[0].sigma_major, l.smaj, 0.1);
	CHECK_NEAR(f.lobe[0].sigma_minor, l.smin, 0.3);
	CHECK_NEAR(f.lobe[0].theta, l.th, 0.05);
	for (int c = 0; c < 3; c++)
		CHECK_NEAR(f.lobe[0].a[c], l.a[c], 0.01 * l.a[c]);
	CHECK(fit_finite(&f));
}

/* Mirror: a lobe far narrower than a monitor pixel keeps its position and weight. */
static void test_subpixel_lobe(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe l = { { 0.9, 0.9, 0.9 }, 301.5, 77.5, 0.2, 0.2, 0 };
	struct em_fit f;
	CHECK_OK(fit(&l, 1, 0, &f));
	CHECK(f.count == 1);
	CHECK_NEAR(f.lobe[0].u, l.u, 0.1);
	CHECK_NEAR(f.lobe[0].v, l.v, 0.1);
	CHECK(f.lobe[0].sigma_major < 0.7);
	CHECK_NEAR(f.lobe[0].a[0], 0.9, 0.01);
	CHECK(fit_finite(&f));
}

/* Frosted: a lobe wider than a quarter of the monitor, cut by its edges. */
static void test_wide_lobe(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe l = { { 0.5, 0.45, 0.4 }, 230, 140, 150, 110, 0.2 };
	struct em_fit f;
	CHECK_OK(fit(&l, 1, 0, &f));
	CHECK(f.count >= 1);
	CHECK_NEAR(f.lobe[0].u, l.u, 5);
	CHECK_NEAR(f.lobe[0].v, l.v, 5);
	CHECK_NEAR(f.lobe[0].sigma_major, l.smaj, 15);
	CHECK_NEAR(f.lobe[0].a[0], l.a[0], 0.05);
	CHECK(fit_finite(&f));
}

/* A lobe cut by the monitor's left edge. */
static void test_edge_lobe(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe l = { { 0.7, 0.7, 0.7 }, 2.0, 130, 6, 4, 0 };
	struct em_fit f;
	CHECK_OK(fit(&l, 1, 0, &f));
	CHECK(f.count >= 1);
	CHECK_NEAR(f.lobe[0].u, l.u, 1.0);
	CHECK_NEAR(f.lobe[0].v, l.v, 0.5);
	CHECK_NEAR(f.lobe[0].a[0], l.a[0], 0.07);
	CHECK(fit_finite(&f));
	/* what is off the monitor is extrapolated: the share on it (em_format.h) says how much,
	 * the truth's (u = 2, sigma 6 across the edge: Phi(1/3) = 0.63) within the fit's error */
	struct em_lobe t = { { 0.7, 0.7, 0.7 }, 2.0, 130, 6, 4, 0 };
	double want = em_lobe_share_on(&t, MW, MH);
	CHECK_NEAR(want, 0.6306, 1e-3);
	CHECK_NEAR(em_lobe_share_on(&f.lobe[0], MW, MH), want, 0.1);
	CHECK(em_lobe_share_on(&f.lobe[0], MW, MH) < EM_CUT_SHARE);
}

/* The share of a lobe on its monitor: whole inside, half at an edge, a quarter at a corner, ~0 beyond. */
static void test_share_on_monitor(void)
{
	struct em_lobe l = { { 1, 1, 1 }, 240, 135, 8, 3, 0.7 };
	CHECK_NEAR(em_lobe_share_on(&l, MW, MH), 1, 1e-9);
	l.u = 0;
	l.theta = 0;
	CHECK_NEAR(em_lobe_share_on(&l, MW, MH), 0.5, 1e-9);
	l.v = MH;
	CHECK_NEAR(em_lobe_share_on(&l, MW, MH), 0.25, 1e-9);
	l.u = -0.25 * MW;
	CHECK(em_lobe_share_on(&l, MW, MH) < 1e-6);
	l.theta = 1.2; /* turned: the marginals' widths mix, the share stays in [0, 1] */
	l.u = 4;
	double q = em_lobe_share_on(&l, MW, MH);
	CHECK(q > 0.1 && q < 0.5);
}

/*
 * Two lobes one sigma apart. One lobe reproduces their sweeps to 0.2 % RMS,
 * below the default try2_rel (1 % RMS), so by default one elongated lobe with
 * the whole amplitude is the answer; with try2_rel = 0 both are resolved.
 */
static void test_two_close_lobes(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe l[2] = { { { 0.5, 0.5, 0.5 }, 200, 120, 4, 4, 0 },
			      { { 0.35, 0.35, 0.35 }, 204, 120, 4, 4, 0 } };
	struct em_fit f;
	CHECK_OK(fit(l, 2, 0, &f));
	CHECK(f.count >= 1);
	CHECK(fit_finite(&f));
	if (f.count == 1) {
		CHECK_NEAR(f.lobe[0].u, (0.5 * 200 + 0.35 * 204) / 0.85, 0.3);
		CHECK_NEAR(f.lobe[0].a[0], 0.85, 0.03);
		CHECK(f.lobe[0].sigma_major > 4.2 && f.lobe[0].sigma_minor < 4.2);
		CHECK(fabs(f.lobe[0].theta) < 0.1);
	}
	try2_rel_ = 0;
	CHECK_OK(fit(l, 2, 0, &f));
	try2_rel_ = -1;
	CHECK(f.count == 2);
	double ua = f.lobe[0].u, ub = f.lobe[1].u;
	CHECK_NEAR(fmin(ua, ub), 200, 0.7);
	CHECK_NEAR(fmax(ua, ub), 204, 0.7);
	CHECK_NEAR(f.lobe[0].a[0] + f.lobe[1].a[0], 0.85, 0.03);
	CHECK(fit_finite(&f));
}

/* Reflection + refraction: two far-apart lobes of different width. */
static void test_two_far_lobes(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe l[2] = { { { 0.6, 0.5, 0.4 }, 120, 60, 3, 2, 0.3 },
			      { { 0.1, 0.1, 0.1 }, 360, 200, 1, 1, 0 } };
	struct em_fit f;
	CHECK_OK(fit(l, 2, 0, &f));
	CHECK(f.count == 2);
	CHECK_NEAR(f.lobe[0].u, 120, 0.2);
	CHECK_NEAR(f.lobe[0].v, 60, 0.2);
	CHECK_NEAR(f.lobe[1].u, 360, 0.3);
	CHECK_NEAR(f.lobe[1].v, 200, 0.3);
	CHECK_NEAR(f.lobe[1].a[0], 0.1, 0.01);
}

/*
 * A sharp lobe on a broad, weaker plateau (thin glass at low resolution: a
 * pixel sees one refraction sharply and a caustic-like spread beside it),
 * under sparse wide sweeps (2.5 sigma apart, as a demo-resolution plan): the
 * sweeps show one peak with a shoulder, whose residual after the first lobe
 * is broad; the second lobe must be found (from the residual's moments) with
 * each lobe's light where it is.
 */
static void test_peak_on_plateau(void)
{
	setup(16, 12, 20, 0, 12);
	struct tlobe l[2] = { { { 0.6, 0.6, 0.6 }, 200, 120, 3, 2, 0.2 },
			      { { 0.4, 0.4, 0.4 }, 250, 110, 22, 5, -0.3 } };
	struct em_fit f;
	CHECK_OK(fit(l, 2, 0, &f));
	CHECK(fit_finite(&f));
	CHECK(f.count == 2);
	if (f.count != 2) {
		for (int i = 0; i < f.count; i++)
			printf("  lobe %d: a %.3f at (%.2f, %.2f) sigma %.2f/%.2f theta %.2f\n", i,
			       f.lobe[i].a[0], f.lobe[i].u, f.lobe[i].v, f.lobe[i].sigma_major,
			       f.lobe[i].sigma_minor, f.lobe[i].theta);
		return;
	}
	int s = f.lobe[0].sigma_major < f.lobe[1].sigma_major ? 0 : 1; /* the sharp one */
	const struct em_lobe *a = &f.lobe[s], *b = &f.lobe[1 - s];
	CHECK_NEAR(a->u, 200, 1.0);
	CHECK_NEAR(a->v, 120, 1.0);
	CHECK_NEAR(a->a[0], 0.6, 0.05);
	CHECK_NEAR(b->u, 250, 3.0);
	CHECK_NEAR(b->v, 110, 3.0);
	CHECK_NEAR(b->a[0], 0.4, 0.05);
	CHECK(b->sigma_major > 15 && b->sigma_major < 30);
}

/* With noise a single lobe stays single (the second must earn its keep). */
static void test_no_overfit(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe l = { { 0.8, 0.8, 0.8 }, 250, 150, 3, 2, 0.4 };
	struct em_fit f;
	CHECK_OK(fit(&l, 1, 2e-3, &f));
	CHECK(f.count == 1);
	CHECK_NEAR(f.lobe[0].u, 250, 0.2);
}

/* Four directions only (Chuang et al.): h, v and both diagonals. */
static void test_four_directions(void)
{
	setup(60, 40, 60, 60, 6);
	struct tlobe l = { { 0.8, 0.6, 0.3 }, 173.4, 91.2, 4.0, 1.5, 0.7 };
	struct em_fit f;
	CHECK_OK(fit(&l, 1, 0, &f));
	CHECK(f.count == 1);
	CHECK_NEAR(f.lobe[0].u, l.u, 0.1);
	CHECK_NEAR(f.lobe[0].v, l.v, 0.1);
	CHECK_NEAR(f.lobe[0].theta, l.th, 0.1);
	/* and the demo plan's sparse sweeps (8 / 6 / 10, sigma 24) */
	setup(8, 6, 10, 0, 24);
	CHECK_OK(fit(&l, 1, 0, &f));
	CHECK(f.count >= 1);
	CHECK_NEAR(f.lobe[0].u, l.u, 1.5);
	CHECK_NEAR(f.lobe[0].v, l.v, 1.5);
	CHECK(fit_finite(&f));
}

static void test_saturated_and_dark(void)
{
	setup(100, 75, 125, 0, 6);
	struct em_opts o;
	em_opts_default(&o);
	struct em_work *w = em_work_new(&ss);
	struct em_fit f;
	for (size_t k = 0; k < 3 * plan.n; k++)
		ybuf[k] = INFINITY;
	CHECK_OK(em_fit_pixel(&ss, &o, w, ybuf, &f));
	CHECK(f.count == 0 && f.residual == EM_RESIDUAL_SATURATED);
	for (size_t k = 0; k < 3 * plan.n; k++)
		ybuf[k] = NAN;
	CHECK_OK(em_fit_pixel(&ss, &o, w, ybuf, &f));
	CHECK(f.count == 0 && f.residual == EM_RESIDUAL_SATURATED);
	for (size_t k = 0; k < 3 * plan.n; k++)
		ybuf[k] = 0;
	CHECK_OK(em_fit_pixel(&ss, &o, w, ybuf, &f));
	CHECK(f.count == 0 && f.residual == 0);
	struct rng r;
	rng_seed(&r, 3);
	for (size_t k = 0; k < 3 * plan.n; k++)
		ybuf[k] = (float)(1e-6 * rng_normal(&r));
	CHECK_OK(em_fit_pixel(&ss, &o, w, ybuf, &f));
	CHECK(f.count == 0 && isfinite(f.residual) && f.residual >= 0);
	/* partly saturated: the saturated sweeps are left out, the lobe still found */
	struct tlobe l = { { 0.8, 0.8, 0.8 }, 250, 150, 3, 2, 0.4 };
	synth(&plan, &l, 1, ybuf, 0, 1);
	for (size_t k = 0; k < plan.n; k += 7)
		ybuf[3 * k] = INFINITY;
	CHECK_OK(em_fit_pixel(&ss, &o, w, ybuf, &f));
	CHECK(f.count == 1);
	CHECK_NEAR(f.lobe[0].u, 250, 0.1);
	CHECK(fit_finite(&f));
	em_work_free(w);
}

static void test_sweepset_errors(void)
{
	struct vt_err err = { "" };
	struct em_sweepset s2;
	make_sweeps(&plan, 20, 0, 0, 0, 6);
	CHECK(em_sweepset_init(&s2, plan.sw, plan.n, MW, MH, &err) == -VT_ECONFIG);
	CHECK(strstr(err.msg, "non-parallel") != NULL);
	make_sweeps(&plan, 20, 20, 0, 0, 6);
	plan.sw[3].offset_px = plan.sw[2].offset_px;
	CHECK(em_sweepset_init(&s2, plan.sw, plan.n, MW, MH, &err) == -VT_ECONFIG);
	CHECK(strstr(err.msg, "same direction and offset") != NULL);
	make_sweeps(&plan, 20, 20, 0, 0, 6);
	plan.sw[5].sigma2 = 0;
	CHECK(em_sweepset_init(&s2, plan.sw, plan.n, MW, MH, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, "sigma") != NULL);
	make_sweeps(&plan, 20, 20, 0, 0, 6);
	plan.sw[1].du = 3;
	CHECK(em_sweepset_init(&s2, plan.sw, plan.n, MW, MH, &err) == -VT_ERANGE);
}

/*
 * Many random single lobes (sub-pixel to 5 px, oriented) with noise 1e-3: one
 * lobe each, never two. Speed is measured in tests/bench/bench_fit.sh (CPU
 * and wall px/s, the 1-megapixel view), not here.
 */
static void test_random_single(void)
{
	setup(100, 75, 125, 0, 6);
	enum { N = 64 };
	static float ys[N][3 * 400];
	struct rng r;
	rng_seed(&r, 11);
	for (int i = 0; i < N; i++) {
		struct tlobe l = { { 0.8, 0.7, 0.6 }, 50 + 380 * rng_uniform(&r),
				   30 + 200 * rng_uniform(&r), 0.3 + 5 * rng_uniform(&r), 0.3, 0.5 };
		l.smin = l.smaj * (0.3 + 0.7 * rng_uniform(&r));
		synth(&plan, &l, 1, ys[i], 1e-3, (uint64_t)i);
	}
	struct em_opts o;
	em_opts_default(&o);
	struct em_work *w = em_work_new(&ss);
	struct em_fit f;
	int ones = 0;
	for (int i = 0; i < N; i++) {
		CHECK_OK(em_fit_pixel(&ss, &o, w, ys[i], &f));
		ones += f.count == 1;
	}
	CHECK(ones >= N - 2);
	em_work_free(w);
}

/* Every lobe of f within the bounds (em_lobe_valid, spelled out). */
static bool lobes_bounded(const struct em_fit *f)
{
	if (f->count < 0 || f->count > 2 || !isfinite(f->residual))
		return false;
	for (int l = 0; l < f->count; l++) {
		const struct em_lobe *lo = &f->lobe[l];
		if (!em_lobe_valid(lo, MW, MH))
			return false;
		for (int c = 0; c < 3; c++)
			if (!(lo->a[c] >= 0 && lo->a[c] <= EM_AMP_MAX))
				return false;
		if (!(lo->u >= -0.25 * MW && lo->u <= 1.25 * MW && lo->v >= -0.25 * MH &&
		      lo->v <= 1.25 * MH))
			return false;
		if (!(lo->sigma_minor >= 0.05 * (1 - 1e-9) && lo->sigma_major >= lo->sigma_minor &&
		      lo->sigma_major <= MW))
			return false;
	}
	return true;
}

/*
 * Impossible data never gives an impossible lobe: pure noise, a spike, a flat
 * response, huge and negative values, lobes centred beyond the monitor edge,
 * wider than the monitor, brighter than the monitor, random lobes near the
 * edges, one sweep group dark. Every output lobe is finite, centred within a
 * quarter monitor of it, sigma in [0.05 px, monitor width], amplitude in
 * [0, EM_AMP_MAX].
 */
static void test_bounds(void)
{
	setup(100, 75, 125, 0, 6);
	struct em_opts o;
	em_opts_default(&o);
	struct em_work *w = em_work_new(&ss);
	struct em_fit f;
	struct rng r;
	rng_seed(&r, 5);
	int bad = 0, cases = 0, lobes = 0;
	for (int kind = 0; kind < 12; kind++)
		for (int rep = 0; rep < 6; rep++) {
			size_t n = plan.n;
			struct tlobe l = { { 0.5, 0.4, 0.3 }, 240, 135, 3, 2, 0.2 };
			switch (kind) {
			case 0: /* noise only */
				for (size_t k = 0; k < 3 * n; k++)
					ybuf[k] = (float)(1e-2 * rng_normal(&r));
				break;
			case 1: /* one spike */
				memset(ybuf, 0, sizeof(ybuf));
				ybuf[3 * (rng_next(&r) % n) + 1] = 5;
				break;
			case 2: /* flat: the same response to every sweep */
				for (size_t k = 0; k < 3 * n; k++)
					ybuf[k] = 0.3f;
				break;
			case 3: /* huge */
				for (size_t k = 0; k < 3 * n; k++)
					ybuf[k] = (float)(1e6 * rng_uniform(&r));
				break;
			case 4: /* negative */
				for (size_t k = 0; k < 3 * n; k++)
					ybuf[k] = (float)(-0.5 * rng_uniform(&r));
				break;
			case 5: /* centred beyond the left / top edge, its tail on the monitor */
				l.u = -5 - 10 * rep;
				l.v = rep & 1 ? -8 : 100;
				l.smaj = l.smin = 6;
				synth(&plan, &l, 1, ybuf, 1e-4, (uint64_t)rep);
				break;
			case 6: /* wider than the monitor */
				l.smaj = 300 + 200 * rep;
				l.smin = 200;
				synth(&plan, &l, 1, ybuf, 1e-4, (uint64_t)rep);
				break;
			case 7: /* brighter than the monitor (a saturated or mis-scaled merge) */
				l.a[0] = l.a[1] = l.a[2] = 50;
				synth(&plan, &l, 1, ybuf, 1e-3, (uint64_t)rep);
				break;
			case 8: /* random lobes near the edges */
			case 9:
				l.u = rng_uniform(&r) < 0.5 ? 3 * rng_uniform(&r) : MW - 3 * rng_uniform(&r);
				l.v = MH * rng_uniform(&r);
				l.smaj = 0.2 + 10 * rng_uniform(&r);
				l.smin = l.smaj * (0.2 + 0.8 * rng_uniform(&r));
				l.th = rng_uniform(&r) * 3;
				synth(&plan, &l, 1, ybuf, 1e-3, (uint64_t)rep + 100);
				break;
			case 10: /* one direction group dark (a blocked sweep set) */
				synth(&plan, &l, 1, ybuf, 1e-3, (uint64_t)rep);
				for (size_t k = 0; k < 100; k++)
					ybuf[3 * k] = ybuf[3 * k + 1] = ybuf[3 * k + 2] = 0;
				break;
			default: { /* two lobes, one beyond the bottom-right corner */
				struct tlobe two[2] = { l, l };
				two[1].u = MW + 20 + 10 * rep;
				two[1].v = MH + 10;
				two[1].smaj = two[1].smin = 8;
				synth(&plan, two, 2, ybuf, 1e-4, (uint64_t)rep);
			}
			}
			CHECK_OK(em_fit_pixel(&ss, &o, w, ybuf, &f));
			cases++;
			lobes += f.count;
			if (!lobes_bounded(&f)) {
				bad++;
				printf("  kind %d rep %d: count %d u %g v %g smaj %g smin %g a %g\n", kind,
				       rep, f.count, f.lobe[0].u, f.lobe[0].v, f.lobe[0].sigma_major,
				       f.lobe[0].sigma_minor, f.lobe[0].a[0]);
			}
		}
	printf("  bounds: %d cases, %d lobes, %d out of bounds\n", cases, lobes, bad);
	CHECK(bad == 0);
	CHECK(lobes > 0); /* the in-bounds cases still give lobes */
	em_work_free(w);
}

/* A capture set of W x H camera pixels against the back monitor (MW x MH), in dir */
static void sweep_set_init(struct capture_set *cs, const char *dir, size_t w, size_t h)
{
	memset(cs, 0, sizeof(*cs));
	snprintf(cs->dir, sizeof(cs->dir), "%s", dir);
	cs->width = w;
	cs->height = h;
	cs->n_monitors = 1;
	snprintf(cs->monitor[0].name, sizeof(cs->monitor[0].name), "back");
	cs->monitor[0].width_px = MW;
	cs->monitor[0].height_px = MH;
}

/* The entry of sweep k of `plan` (white, sigma_px wide) on the back monitor */
static void sweep_image(struct cs_image *im, size_t k, double sigma_px)
{
	memset(im, 0, sizeof(*im));
	snprintf(im->file, sizeof(im->file), "sweep-%03zu.exr", k);
	im->kind = CS_SWEEP;
	im->monitor = 0;
	im->pat.kind = PAT_SWEEP;
	im->pat.dir[0] = plan.sw[k].du;
	im->pat.dir[1] = plan.sw[k].dv;
	im->pat.offset_px = plan.sw[k].offset_px;
	im->pat.sigma_px = sigma_px;
	im->pat.c1[0] = im->pat.c1[1] = im->pat.c1[2] = 1;
}

/*
 * The stage over a capture set on disk: 8x8 camera pixels that all see one
 * lobe, sweeps written as tiled EXR with the HDR merge's "flags" channel;
 * pixel (3, 4) is flagged saturated in every sweep, pixel (6, 1) in a third.
 */
static void test_run_capture_set(void)
{
	struct vt_err err = { "" };
	struct capture_set cs;
	const char *dir = check_tmpdir();
	static const char *const names[4] = { "R", "G", "B", "flags" };
	sweep_set_init(&cs, dir, 8, 8);
	make_sweeps(&plan, 50, 30, 60, 0, 6);
	struct tlobe l = { { 0.6, 0.5, 0.4 }, 201.3, 90.6, 2.0, 1.2, 0.4 };
	synth(&plan, &l, 1, ybuf, 0, 1);
	struct exrio_write_opts wo = { true, 8, 8, true, EXRIO_ZIP };
	for (size_t k = 0; k < plan.n; k++) {
		struct cs_image im;
		struct vt_image img;
		sweep_image(&im, k, 6);
		CHECK_OK(cs_add(&cs, &im));
		img_alloc(&img, 8, 8, 4, NULL);
		for (size_t p = 0; p < 64; p++) {
			for (int c = 0; c < 3; c++)
				img.data[4 * p + c] = ybuf[3 * k + c];
			img.data[4 * p + 3] = (p == 4 * 8 + 3 || (p == 1 * 8 + 6 && k % 3 == 0))
						      ? (float)HDR_SATURATED : 0.0f;
		}
		char path[1024];
		snprintf(path, sizeof(path), "%s/%s", dir, im.file);
		CHECK_OK(exrio_write(path, &img, names, &wo, &err));
		img_free(&img);
	}
	CHECK_OK(cs_save(&cs, &err));
	struct capture_set cs2;
	CHECK_OK(cs_load(dir, &cs2, &err));
	struct vt_image res, blocks;
	struct em_stats st;
	struct em_opts o;
	em_opts_default(&o);
	CHECK_OK(em_run(&cs2, NULL, &o, &res, &blocks, &st, &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	CHECK(st.n_object == 64 && st.n_saturated == 1 && st.n_blocks == 1);
	CHECK(!st.weighted); /* no variance channel: unweighted, as before */
	struct em_fit f;
	em_unpack(img_px(&res, 3, 4), &f);
	CHECK(f.count == 0 && f.residual == EM_RESIDUAL_SATURATED);
	em_unpack(img_px(&res, 6, 1), &f);
	CHECK(f.count == 1);
	CHECK_NEAR(f.lobe[0].u, l.u, 0.05);
	em_unpack(img_px(&res, 0, 0), &f);
	CHECK(f.count == 1);
	CHECK_NEAR(f.lobe[0].u, l.u, 0.05);
	CHECK_NEAR(f.lobe[0].v, l.v, 0.05);
	CHECK_NEAR(f.lobe[0].a[1], 0.5, 0.01);
	for (size_t i = 0; i < img_count(&res); i++)
		CHECK(isfinite(res.data[i]));
	img_free(&res);
	img_free(&blocks);
	cs_free(&cs2);
	cs_free(&cs);
}

/*
 * The ring around the silhouette: an object pixel on the last column of its
 * 8x8 block stores the next block too, so its background neighbour across
 * the block edge has its straight-through D (a noisy alpha that leaves an
 * edge pixel out composites it as B(D), not as a pixel without data); and
 * the reader gives the pixels of a block the file did not store as without
 * data (Du = Dv = -1), not as the zeros that would read as D = (0, 0).
 */
static void test_run_ring(void)
{
	struct vt_err err = { "" };
	struct capture_set cs;
	char dir[1024], out[1100];
	static const char *const names[3] = { "R", "G", "B" };
	const size_t W = 24, H = 8;
	snprintf(dir, sizeof(dir), "%s/ring", check_tmpdir());
	snprintf(out, sizeof(out), "%s/fit", dir);
	CHECK(mkdir(dir, 0755) == 0);
	sweep_set_init(&cs, dir, W, H);
	make_sweeps(&plan, 50, 30, 60, 0, 6);
	struct tlobe l = { { 0.9, 0.9, 0.9 }, 201.3, 90.6, 1.0, 1.0, 0 };
	synth(&plan, &l, 1, ybuf, 0, 1);
	struct exrio_write_opts wo = { true, 8, 8, true, EXRIO_ZIP };
	for (size_t k = 0; k < plan.n; k++) {
		struct cs_image im;
		struct vt_image img;
		sweep_image(&im, k, 6);
		CHECK_OK(cs_add(&cs, &im));
		img_alloc(&img, W, H, 3, NULL);
		for (size_t p = 0; p < W * H; p++)
			for (int c = 0; c < 3; c++)
				img.data[3 * p + c] = ybuf[3 * k + c];
		char path[1200];
		snprintf(path, sizeof(path), "%s/%s", dir, im.file);
		CHECK_OK(exrio_write(path, &img, names, &wo, &err));
		img_free(&img);
	}
	CHECK_OK(cs_save(&cs, &err));
	struct capture_set cs2;
	CHECK_OK(cs_load(dir, &cs2, &err));
	struct vt_image alpha, res, blocks, back;
	img_alloc(&alpha, W, H, 2, NULL);
	alpha.data[2 * (3 * W + 7)] = alpha.data[2 * (3 * W + 7) + 1] = 1; /* (7, 3) */
	struct em_stats st;
	struct em_opts o;
	em_opts_default(&o);
	CHECK_OK(em_run(&cs2, &alpha, &o, &res, &blocks, &st, &err));
	CHECK(st.n_object == 1 && st.n_blocks == 2);
	CHECK(blocks.data[0] == 1 && blocks.data[1] == 1 && blocks.data[2] == 0);
	const float *px = img_px(&res, 8, 3); /* background, across the block edge */
	CHECK_NEAR(px[EM_CH_DU], l.u, 0.5);
	CHECK_NEAR(px[EM_CH_DV], l.v, 0.5);
	/* the file: pixels of the block not stored are without data */
	CHECK_OK(fitio_write_envmatte(out, &res, &blocks, NULL, &err));
	CHECK_OK(fitio_read_envmatte(out, &back, NULL, &err));
	CHECK(back.width == W && back.height == H);
	CHECK_NEAR(img_px(&back, 8, 3)[EM_CH_DU], l.u, 0.5);
	struct em_fit f;
	em_unpack(img_px(&back, 7, 3), &f);
	CHECK(f.count == 1);
	px = img_px(&back, 20, 3);
	em_unpack(px, &f);
	CHECK(f.count == 0 && px[EM_CH_DU] == -1 && px[EM_CH_DV] == -1);
	img_free(&back);
	img_free(&alpha);
	img_free(&res);
	img_free(&blocks);
	cs_free(&cs2);
	cs_free(&cs);
}

/*
 * A matte written before the "block" channel reads as it is (no pixel taken
 * for one without data), and a damaged file fails with its path named.
 */
static void test_read_old_matte(void)
{
	const size_t W = 5, H = 3;
	char dir[1024];
	struct vt_err err = { "" };
	struct vt_image em, back;
	struct em_fit f = { .count = 1, .residual = 0.01 };
	f.lobe[0] = (struct em_lobe){ { 0.3, 0.2, 0.1 }, 40.5, 30.25, 2, 1, 0.3 };
	snprintf(dir, sizeof(dir), "%s/oldmatte", check_tmpdir());
	CHECK(mkdir(dir, 0755) == 0);
	img_alloc(&em, W, H, EM_CHANNELS, NULL);
	for (size_t p = 0; p < W * H; p++) {
		em_pack(&f, em.data + p * EM_CHANNELS);
		em.data[p * EM_CHANNELS + EM_CH_DU] = (float)p; /* a pixel's own Du */
	}
	char path[1200];
	snprintf(path, sizeof(path), "%s/envmatte.exr", dir);
	struct exrio_write_opts wo = { 0 };
	CHECK_OK(exrio_write(path, &em, em_channel_names, &wo, &err));
	CHECK_OK(fitio_read_envmatte(dir, &back, NULL, &err));
	CHECK(back.width == W && back.height == H && back.channels == EM_CHANNELS);
	CHECK(!memcmp(back.data, em.data, W * H * EM_CHANNELS * sizeof(float)));
	img_free(&back);
	/* cut the file short: an error naming it, not a matte */
	FILE *fp = fopen(path, "r+");
	CHECK(fp && fseek(fp, 0, SEEK_END) == 0);
	long n = ftell(fp);
	CHECK(ftruncate(fileno(fp), n / 2) == 0);
	fclose(fp);
	CHECK(fitio_read_envmatte(dir, &back, NULL, &err) != 0);
	CHECK(strstr(err.msg, "envmatte.exr") != NULL);
	img_free(&em);
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/*
 * Lobes the sweeps cannot size take their footprint's (em_run.h): 10x10
 * camera pixels seeing the monitor through a smooth map, lobe centres 4.5 px
 * apart per camera pixel and each lobe the pixel's footprint (variance
 * 4.5^2 / 12, sigma 1.30 px) times `scale`, on 18-px sweeps under shot noise
 * at SNR 100 with the variance channel. scale 1: the fit alone scatters the
 * widths (the sweeps see them as a 0.5 % change of their response's
 * variance: 12 of 100 within 10 % of the truth, the lowest tenth at the
 * floor, 0.04x); from the neighbours' centres (the lobes flagged size_free)
 * 78 of 100, the lowest tenth at 0.96x, the highest at 1.27x (the lobes
 * sized at 0.5 px or more kept their noisy width); with the BIC test of the
 * fitted size against the footprint's (em_sizetest.h) 100 of 100, the
 * highest tenth at 1.03x. scale 3 (lobes 3.9 px, 9x the footprint's
 * variance, still below the sweeps' resolution): the data prefer the fitted
 * size, which stays (median within 10 %, not sent to the footprint).
 */
static void run_footprint(double scale)
{
	struct vt_err err = { "" };
	struct capture_set cs;
	char dir[1024];
	static const char *const names[7] = { "R", "G", "B", "flags", "variance.R", "variance.G",
					      "variance.B" };
	enum { N = 10 };
	const double step = 4.5, s0 = scale * step / sqrt(12.0);
	snprintf(dir, sizeof(dir), "%s/footprint-%g", check_tmpdir(), scale);
	CHECK(mkdir(dir, 0755) == 0);
	sweep_set_init(&cs, dir, N, N);
	make_sweeps(&plan, 10, 8, 12, 0, 18);
	static float y[N * N][3 * 400], var[N * N][3 * 400];
	struct rng r;
	rng_seed(&r, 91);
	for (size_t p = 0; p < N * N; p++) {
		struct tlobe l = { { 0.8, 0.7, 0.6 }, 190 + step * (double)(p % N),
				   100 + step * (double)(p / N), s0, s0, 0 };
		synth(&plan, &l, 1, y[p], 0, 1);
		double peak = 0;
		for (size_t i = 0; i < 3 * plan.n; i++)
			peak = fmax(peak, y[p][i]);
		double K = peak / (100.0 * 100.0), r2 = 1e-4 * K * peak;
		for (size_t i = 0; i < 3 * plan.n; i++) {
			var[p][i] = (float)(K * fmax(y[p][i], 0) + r2);
			y[p][i] = (float)(y[p][i] + sqrt(var[p][i]) * rng_normal(&r));
		}
	}
	struct exrio_write_opts wo = { true, 8, 8, true, EXRIO_ZIP };
	for (size_t k = 0; k < plan.n; k++) {
		struct cs_image im;
		struct vt_image img;
		sweep_image(&im, k, 18);
		CHECK_OK(cs_add(&cs, &im));
		img_alloc(&img, N, N, 7, NULL);
		for (size_t p = 0; p < N * N; p++) {
			for (int c = 0; c < 3; c++) {
				img.data[7 * p + c] = y[p][3 * k + c];
				img.data[7 * p + 4 + c] = var[p][3 * k + c];
			}
			img.data[7 * p + 3] = 0;
		}
		char path[1100];
		snprintf(path, sizeof(path), "%s/%s", dir, im.file);
		CHECK_OK(exrio_write_mixed(path, &img, names, &wo, 0x70u, true, &err));
		img_free(&img);
	}
	CHECK_OK(cs_save(&cs, &err));
	struct capture_set cs2;
	CHECK_OK(cs_load(dir, &cs2, &err));
	struct vt_image res, blocks;
	struct em_stats st;
	struct em_opts o;
	em_opts_default(&o);
	CHECK_OK(em_run(&cs2, NULL, &o, &res, &blocks, &st, &err));
	CHECK(st.weighted && st.n_object == N * N);
	double lr[N * N];
	size_t n1 = 0, close = 0;
	for (size_t p = 0; p < N * N; p++) {
		struct em_fit f;
		em_unpack(res.data + p * EM_CHANNELS, &f);
		if (f.count != 1)
			continue;
		lr[n1] = 0.5 * log(f.lobe[0].sigma_major * f.lobe[0].sigma_minor / (s0 * s0));
		close += fabs(lr[n1]) < log(1.1);
		n1++;
	}
	CHECK(n1 >= N * N * 9 / 10);
	if (n1) {
		qsort(lr, n1, sizeof(double), cmp_double);
		printf("  %zu one-lobe pixels, width / footprint: median %.3f (10 %% %.3f, 90 %% %.3f), "
		       "%zu within 10 %%\n",
		       n1, exp(lr[n1 / 2]), exp(lr[n1 / 10]), exp(lr[9 * n1 / 10]), close);
	}
	if (scale == 1) {
		CHECK(close >= n1 * 95 / 100);
		CHECK(n1 && lr[n1 / 10] > log(0.9) && lr[9 * n1 / 10] < log(1.1));
	} else {
		CHECK(n1 && fabs(lr[n1 / 2]) < log(1.1));
	}
	img_free(&res);
	img_free(&blocks);
	cs_free(&cs2);
	cs_free(&cs);
}

static void test_run_footprint(void) { run_footprint(1); }
static void test_run_footprint_wide(void) { run_footprint(3); }

/*
 * A pixel that sees no monitor, only the sensor's noise (sigma 1e-3, so its
 * peak is well above the `dark` threshold): weighted, the first lobe must
 * beat the known noise like the second, and no draw of 20 gets one.
 */
static void test_weighted_no_signal(void)
{
	setup(100, 75, 125, 0, 6);
	static float y[3 * 400], var[3 * 400];
	struct em_opts o;
	em_opts_default(&o);
	struct em_work *w = em_work_new(&ss);
	CHECK(w != NULL);
	if (!w)
		return;
	int lobes[2] = { 0, 0 };
	for (int d = 0; d < 20; d++) {
		struct rng r;
		rng_seed(&r, 500 + (uint64_t)d);
		for (size_t i = 0; i < 3 * ss.n; i++) {
			var[i] = 1e-6f;
			y[i] = (float)(1e-3 * rng_normal(&r));
		}
		for (int weighted = 0; weighted < 2; weighted++) {
			struct em_fit f;
			CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, weighted ? var : NULL, &f));
			lobes[weighted] += f.count > 0;
		}
	}
	printf("  noise only: a lobe in %d/20 draws unweighted, %d/20 weighted\n", lobes[0], lobes[1]);
	CHECK(lobes[1] == 0);
	em_work_free(w);
}

/*
 * em_run on sweeps that carry the merge's variance (lib/capture_set.h), 64
 * pixels of one lobe under 3 % shot noise at the peak, each its own draw:
 * weighted by the channel, at most 1 pixel gets a second lobe; with
 * use_variance off (today's fit) the same files are read unweighted.
 */
static void test_run_variance(void)
{
	struct vt_err err = { "" };
	struct capture_set cs;
	char dir[1024];
	static const char *const names[7] = { "R", "G", "B", "flags", "variance.R", "variance.G",
					      "variance.B" };
	snprintf(dir, sizeof(dir), "%s/var", check_tmpdir());
	CHECK(mkdir(dir, 0755) == 0);
	sweep_set_init(&cs, dir, 8, 8);
	make_sweeps(&plan, 100, 75, 125, 0, 6);
	struct tlobe l = { { 0.8, 0.7, 0.6 }, 250.3, 150.6, 3, 2, 0.4 };
	synth(&plan, &l, 1, ybuf, 0, 1);
	double peak = 0;
	for (size_t i = 0; i < 3 * plan.n; i++)
		peak = fmax(peak, ybuf[i]);
	double K = 1e-3 * peak, r2 = 1e-8 * peak * peak;
	struct exrio_write_opts wo = { true, 8, 8, true, EXRIO_ZIP };
	struct rng r;
	rng_seed(&r, 77);
	for (size_t k = 0; k < plan.n; k++) {
		struct cs_image im;
		struct vt_image img;
		sweep_image(&im, k, 6);
		CHECK_OK(cs_add(&cs, &im));
		img_alloc(&img, 8, 8, 7, NULL);
		for (size_t p = 0; p < 64; p++) {
			for (int c = 0; c < 3; c++) {
				double v = K * fmax(ybuf[3 * k + c], 0) + r2;
				img.data[7 * p + c] = (float)(ybuf[3 * k + c] + sqrt(v) * rng_normal(&r));
				img.data[7 * p + 4 + c] = (float)v;
			}
			img.data[7 * p + 3] = 0;
		}
		char path[1100];
		snprintf(path, sizeof(path), "%s/%s", dir, im.file);
		CHECK_OK(exrio_write_mixed(path, &img, names, &wo, 0x70u, true, &err));
		img_free(&img);
	}
	CHECK_OK(cs_save(&cs, &err));
	struct capture_set cs2;
	CHECK_OK(cs_load(dir, &cs2, &err));
	size_t two[2] = { 0, 0 };
	for (int weighted = 0; weighted < 2; weighted++) {
		struct vt_image res, blocks;
		struct em_stats st;
		struct em_opts o;
		em_opts_default(&o);
		o.use_variance = weighted;
		CHECK_OK(em_run(&cs2, NULL, &o, &res, &blocks, &st, &err));
		if (err.msg[0])
			printf("  %s\n", err.msg);
		CHECK(st.weighted == (bool)weighted);
		CHECK(st.n_object == 64);
		two[weighted] = st.lobes[2];
		if (weighted) {
			double du = 0;
			for (size_t p = 0; p < 64; p++) {
				struct em_fit f;
				em_unpack(res.data + p * EM_CHANNELS, &f);
				CHECK(f.count >= 1);
				if (f.count == 1)
					du = fmax(du, hypot(f.lobe[0].u - l.u, f.lobe[0].v - l.v));
			}
			CHECK(du < 0.4);
		}
		img_free(&res);
		img_free(&blocks);
	}
	printf("  2-lobe pixels: %zu/64 unweighted, %zu/64 weighted\n", two[0], two[1]);
	CHECK(two[1] <= 1);
	cs_free(&cs2);
	cs_free(&cs);
}

/*
 * Shot noise (variance proportional to the response, as the HDR merge
 * reports it) on one lobe: the far sweeps see only the small read noise, so
 * the unweighted fit, which judges the second lobe against them, takes the
 * peak's shot noise for structure. Weighted by the variance (the merge's
 * channel) the second lobe must beat the known noise: at most 1 in 40
 * noise draws gets one (the target is <= 2 % of one-lobe pixels), and the
 * lobe is where it was (0.15 px at this noise). Without a variance it is today's fit.
 */
static void test_weighted_shot_noise(void)
{
	setup(100, 75, 125, 0, 6);
	struct tlobe l = { { 0.8, 0.7, 0.6 }, 250.3, 150.6, 3, 2, 0.4 };
	static float clean[3 * 400], y[3 * 400], var[3 * 400];
	synth(&plan, &l, 1, clean, 0, 1);
	double peak = 0;
	for (size_t i = 0; i < 3 * ss.n; i++)
		peak = fmax(peak, clean[i]);
	/* 3 % shot noise at the peak (SNR 32: a 10^3-electron sample), read
	 * noise 1e-4 of the peak (measured when written: 25/40 draws get 2
	 * lobes unweighted, 0/40 weighted) */
	double K = 1e-3 * peak, r2 = 1e-8 * peak * peak;
	struct em_opts o;
	em_opts_default(&o);
	struct em_work *w = em_work_new(&ss);
	CHECK(w != NULL);
	if (!w)
		return;
	enum { DRAWS = 40 };
	int two[2] = { 0, 0 }, one_w = 0;
	double du = 0, dv = 0;
	for (int d = 0; d < DRAWS; d++) {
		struct rng r;
		rng_seed(&r, 1000 + (uint64_t)d);
		for (size_t i = 0; i < 3 * ss.n; i++) {
			var[i] = (float)(K * fmax(clean[i], 0) + r2);
			y[i] = (float)(clean[i] + sqrt(var[i]) * rng_normal(&r));
		}
		for (int weighted = 0; weighted < 2; weighted++) {
			struct em_fit f;
			CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, weighted ? var : NULL, &f));
			CHECK(f.count >= 1);
			two[weighted] += f.count == 2;
			if (weighted && f.count == 1) {
				one_w++;
				du = fmax(du, fabs(f.lobe[0].u - l.u));
				dv = fmax(dv, fabs(f.lobe[0].v - l.v));
			}
		}
	}
	printf("  2 lobes in %d/%d draws unweighted, %d/%d weighted; one-lobe centre within %.3f, %.3f px\n",
	       two[0], DRAWS, two[1], DRAWS, du, dv);
	CHECK(two[1] <= 1);
	CHECK(one_w >= DRAWS - 1);
	CHECK(du < 0.3 && dv < 0.3);
	em_work_free(w);
}

/*
 * y = clean plus honest noise, var its variance: shot noise to SNR snr at
 * the peak of clean, read noise rd times the peak's shot variance.
 */
static void honest_noise(const float *clean, float *y, float *var, double snr, double rd,
			 struct rng *r)
{
	double peak = 0;
	for (size_t i = 0; i < 3 * ss.n; i++)
		peak = fmax(peak, clean[i]);
	double K = peak / (snr * snr), r2 = rd * K * peak;
	for (size_t i = 0; i < 3 * ss.n; i++) {
		var[i] = (float)(K * fmax(clean[i], 0) + r2);
		y[i] = (float)(clean[i] + sqrt(var[i]) * rng_normal(r));
	}
}

/* The demo plan's sparse sweeps (10 + 8 + 12, sigma 18 px), default options
 * into o, and a workspace (NULL, checked, on allocation failure). */
static struct em_work *sparse_setup(struct em_opts *o)
{
	setup(10, 8, 12, 0, 18);
	em_opts_default(o);
	struct em_work *w = em_work_new(&ss);
	CHECK(w != NULL);
	return w;
}

/* One Gaussian of random place, size and shape on the monitor. */
static struct tlobe random_lobe(struct rng *r)
{
	struct tlobe l = { { 0.8, 0.7, 0.6 }, 60 + 360 * rng_uniform(r), 40 + 190 * rng_uniform(r),
			   1 + 6 * rng_uniform(r), 0, 3 * rng_uniform(r) };
	l.smin = l.smaj * (0.3 + 0.7 * rng_uniform(r));
	return l;
}

/* Two elongated lobes of random size on one line along u or v, 60-140 px apart. */
static void line_pair(struct rng *r, struct tlobe l[2])
{
	double th = rng_uniform(r) < 0.5 ? 0 : M_PI / 2, half = 0.5 * (60 + 80 * rng_uniform(r));
	double cu = 140 + 200 * rng_uniform(r), cv = 100 + 70 * rng_uniform(r);
	for (int q = 0; q < 2; q++) {
		double sg = q ? -1 : 1, a = q ? 0.5 + 0.5 * rng_uniform(r) : 1;
		l[q] = (struct tlobe){ { 0.4 * a, 0.35 * a, 0.3 * a }, cu + sg * half * cos(th),
				      cv + sg * half * sin(th), 6 + 14 * rng_uniform(r),
				      0.5 + rng_uniform(r), th };
	}
}

/*
 * Sparse sweeps (the demo plan's 10 + 8 + 12, sigma 18 px on this monitor:
 * 2-3 samples of a lobe per direction) and one Gaussian of random place,
 * size and shape, under honest noise (shot noise to SNR 10, 30 and 100 at
 * the peak, read noise 0.1 of the peak's shot noise variance, the variance
 * given): the noise-free fit is exact, but the one-lobe fit from the noisy
 * closed-form start could stop in a worse basin (its chi^2 had a tail to 10x
 * the 24 degrees of freedom), and a second lobe took up the rest: 4 of these
 * 300 draws got 2 lobes when this was written (17 of 600 at 200 draws a
 * level). The one lobe refined again from the two-lobe fit's lobes merged
 * (their moments) before the test: at most 1 of 300 (0 measured).
 */
static void test_weighted_sparse_sweeps(void)
{
	static float clean[3 * 400], y[3 * 400], var[3 * 400];
	struct em_opts o;
	struct em_work *w = sparse_setup(&o);
	if (!w)
		return;
	enum { DRAWS = 100 };
	static const double snrs[3] = { 10, 30, 100 };
	int two = 0, none = 0;
	for (int si = 0; si < 3; si++)
		for (int d = 0; d < DRAWS; d++) {
			struct rng r;
			rng_seed(&r, 5000 + (uint64_t)d);
			struct tlobe l = random_lobe(&r);
			synth(&plan, &l, 1, clean, 0, 1);
			honest_noise(clean, y, var, snrs[si], 0.1, &r);
			struct em_fit f;
			CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, var, &f));
			two += f.count == 2;
			none += f.count == 0;
		}
	printf("  sparse sweeps, one lobe under honest noise: 2 lobes in %d of %d draws, none in %d\n",
	       two, 3 * DRAWS, none);
	CHECK(two <= 1);
	CHECK(none == 0);
	em_work_free(w);
}

/*
 * Lobe widths on sweeps much wider than the lobe (sigma 18 px against 1.5-3
 * px, 30 sweeps, ~2.7 sweep sigmas apart: the demo plan's 36 px at 160x120),
 * under honest shot noise (SNR 100 at the peak): each direction's response
 * variance measures d'Sigma d to about Sigma's own size, and the fitted
 * lobe's least eigenvalue went to the solver's floor (the least eigenvalue of
 * a noisy matrix is biased low): the median geometric-mean width was 0.28x
 * the truth when this was written, the lowest tenth below 0.17x (sigma_minor
 * at the floor). A round lobe unless the elongation earns its keep (BIC),
 * its variance the posterior mean where the noise cannot resolve it: median
 * within 15 % (1.10x measured), the lowest tenth above 0.5x (0.79x).
 */

static void test_weighted_width_unbiased(void)
{
	static float clean[3 * 400], y[3 * 400], var[3 * 400];
	struct em_opts o;
	struct em_work *w = sparse_setup(&o);
	if (!w)
		return;
	enum { DRAWS = 100 };
	double lr[DRAWS], sv = 0;
	int n1 = 0;
	for (int d = 0; d < DRAWS; d++) {
		struct rng r;
		rng_seed(&r, 7100 + (uint64_t)d);
		struct tlobe l = { { 0.8, 0.7, 0.6 }, 60 + 360 * rng_uniform(&r),
				   40 + 190 * rng_uniform(&r), 1.5 + 1.5 * rng_uniform(&r), 0,
				   3 * rng_uniform(&r) };
		l.smin = l.smaj * (0.6 + 0.4 * rng_uniform(&r));
		synth(&plan, &l, 1, clean, 0, 1);
		honest_noise(clean, y, var, 100, 1e-4, &r);
		struct em_fit f;
		CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, var, &f));
		if (f.count != 1)
			continue;
		const struct em_lobe *g = &f.lobe[0];
		lr[n1++] = 0.5 * log(g->sigma_major * g->sigma_minor / (l.smaj * l.smin));
		sv += (g->sigma_major * g->sigma_major + g->sigma_minor * g->sigma_minor) /
		      (l.smaj * l.smaj + l.smin * l.smin);
	}
	CHECK(n1 >= DRAWS * 9 / 10);
	if (n1 < 1)
		return;
	qsort(lr, (size_t)n1, sizeof(double), cmp_double);
	printf("  narrow lobes on wide sweeps, SNR 100: %d of %d one-lobe fits, width / true: median %.3f"
	       " (10 %% %.3f, 90 %% %.3f), mean variance %.3f\n",
	       n1, DRAWS, exp(lr[n1 / 2]), exp(lr[n1 / 10]), exp(lr[9 * n1 / 10]), sv / n1);
	CHECK(fabs(lr[n1 / 2]) < log(1.15));
	CHECK(lr[n1 / 10] > log(0.5));
	em_work_free(w);
}

/*
 * Two elongated lobes on one line (a line source broken in two, as the wine
 * glass's rim shows the backdrop), on the demo's sparse sweeps under honest
 * noise (SNR 30-300 at the peak, the variance given). One lobe fits them as
 * one long lobe along that line; the two-lobe search then starts from its
 * two halves (workers/envmatte.c, start 5). Without that start, when this
 * was written: 2 lobes in 94 of these 100 draws, both centres within 10 px
 * in 65 (LM from the other starts ended in a worse basin, and the test
 * rejected the second lobe or kept a wrong one); with it 100 and 75; with
 * the early stop also asking that the pair leave no more than the noise
 * explains (a start from a worse basin no longer ends the search before
 * start 5) 100 and 94; with starts 4 and 5 second and third when weighted
 * and max_iter for the starts past that stop's margin (their cost,
 * test_weighted_cost) 100 and 90. The line runs along u or v, where the
 * synthesis is exact and quick.
 */
static void test_weighted_split_pair(void)
{
	static float clean[3 * 400], y[3 * 400], var[3 * 400];
	struct em_opts o;
	struct em_work *w = sparse_setup(&o);
	if (!w)
		return;
	enum { DRAWS = 100 };
	int two = 0, found = 0;
	for (int d = 0; d < DRAWS; d++) {
		struct rng r;
		rng_seed(&r, 9100 + (uint64_t)d);
		struct tlobe l[2];
		line_pair(&r, l);
		synth(&plan, l, 2, clean, 0, 1);
		double snr = 30 * pow(10, rng_uniform(&r));
		honest_noise(clean, y, var, snr, 0.1, &r);
		struct em_fit f;
		CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, var, &f));
		if (f.count != 2)
			continue;
		two++;
		/* both centres found (either order) within 10 px */
		double e[2] = { 0, 0 };
		for (int m = 0; m < 2; m++)
			for (int q = 0; q < 2; q++)
				e[m] = fmax(e[m], hypot(f.lobe[q].u - l[q ^ m].u, f.lobe[q].v - l[q ^ m].v));
		found += fmin(e[0], e[1]) < 10;
	}
	printf("  two lobes on a line, sparse sweeps, honest noise: 2 lobes in %d of %d draws, both"
	       " centres within 10 px in %d\n",
	       two, DRAWS, found);
	CHECK(two >= 98);
	CHECK(found >= 90);
	em_work_free(w);
}

/*
 * The weighted fit's cost against the unweighted one's (issue 16: no stage
 * slower by more than 10 %), in solver evaluations on the same responses, on
 * the demo's sparse sweeps: one Gaussian under honest noise whose given
 * variance leaves out most of the scatter (x 1/100: the simulator's sampling,
 * a model error), and two elongated lobes on a line (the rim of a glass),
 * honest noise. The first costs about 2x by design (one lobe leaves more than
 * the noise, so it is refitted with the model error's weights, and a second
 * lobe is tried); when this was written 2.13x while LM's tolerance followed
 * the given variance alone, 1.94x with it at least the samples' scatter. The
 * second must stay within the issue's 10 %: 1.36x, 1.31x with that tolerance,
 * while on a hard pixel starts 3 and 4 ran before the halves (start 5) and
 * the search did not stop before those had run (the pair above the noise),
 * each start with 3 x max_iter; 1.05x with starts 4 and 5 right after the
 * residual's peaks and max_iter for a start run only because the pair left
 * more than the noise (workers/envmatte.c fit_two_lobes). The draws are those
 * of test_weighted_sparse_sweeps and test_weighted_split_pair, other seeds.
 */
static void test_weighted_cost(void)
{
	static float clean[3 * 400], y[3 * 400], var[3 * 400];
	struct em_opts o;
	struct em_work *w = sparse_setup(&o);
	if (!w)
		return;
	enum { DRAWS = 100 };
	size_t ev[2][2] = { { 0, 0 }, { 0, 0 } }, s0, e0, j0, t0, e1;
	for (int kind = 0; kind < 2; kind++)
		for (int d = 0; d < DRAWS; d++) {
			struct rng r;
			rng_seed(&r, 9300 + (uint64_t)d + 1000 * (uint64_t)kind);
			struct tlobe l[2];
			if (kind == 0)
				l[0] = random_lobe(&r);
			else
				line_pair(&r, l);
			synth(&plan, l, kind + 1, clean, 0, 1);
			honest_noise(clean, y, var, 30 * pow(10, rng_uniform(&r)), 0.1, &r);
			if (kind == 0)
				for (size_t i = 0; i < 3 * ss.n; i++)
					var[i] *= 0.01f;
			struct em_fit f;
			for (int v = 0; v < 2; v++) {
				em_work_counts(w, &s0, &e0, &j0, &t0);
				CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, v ? var : NULL, &f));
				em_work_counts(w, &s0, &e1, &j0, &t0);
				ev[kind][v] += e1 - e0;
			}
		}
	double ratio[2];
	for (int kind = 0; kind < 2; kind++) {
		ratio[kind] = (double)ev[kind][1] / (double)ev[kind][0];
		printf("  %s: solver evaluations weighted / unweighted %zu / %zu = %.3f\n",
		       kind ? "two lobes on a line, honest noise" : "one lobe, variance x 0.01",
		       ev[kind][1], ev[kind][0], ratio[kind]);
	}
	CHECK(ratio[0] <= 2.05);
	CHECK(ratio[1] <= 1.10);
	em_work_free(w);
}

/*
 * The unweighted two-lobe search's cost on a hard pixel (issue 16: no stage
 * slower by more than 10 %): one Gaussian under honest shot noise (SNR 10),
 * fitted without the variance on the demo's sparse sweeps, leaves more than
 * BROAD_REL of its energy to one lobe and no pair earns its keep, so the
 * search runs every start a hard pixel gets. Its LM solves (those of the fit
 * with max_lobes 2 less those with 1) were 6 on 6 of the 48 pixels that try
 * a second lobe while x1 split into round lobes (start 2) still ran after
 * x1's halves (start 5), whose basins it shares there; at most 5 since
 * (scenes' --no-variance instructions +24 % -> +3 % against be28ebc, composite
 * PSNR within 0.02 dB: workers/envmatte.c fit_two_lobes).
 */
static void test_unweighted_cost(void)
{
	static float clean[3 * 400], y[3 * 400], var[3 * 400];
	struct em_opts o;
	struct em_work *w = sparse_setup(&o);
	if (!w)
		return;
	enum { DRAWS = 100 };
	int tried = 0, most = 0, two = 0;
	for (int d = 0; d < DRAWS; d++) {
		struct rng r;
		rng_seed(&r, 9700 + (uint64_t)d);
		struct tlobe l = random_lobe(&r);
		synth(&plan, &l, 1, clean, 0, 1);
		honest_noise(clean, y, var, 10, 0.1, &r);
		struct em_fit f;
		size_t s[3], t[3], e, j;
		em_work_counts(w, &s[0], &e, &j, &t[0]);
		o.max_lobes = 1;
		CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, NULL, &f));
		em_work_counts(w, &s[1], &e, &j, &t[1]);
		o.max_lobes = 2;
		CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, NULL, &f));
		em_work_counts(w, &s[2], &e, &j, &t[2]);
		two += f.count == 2;
		if (t[2] > t[1]) {
			tried++;
			most = (int)fmax(most, (double)(s[2] - s[1]) - (double)(s[1] - s[0]));
		}
	}
	printf("  one lobe, SNR 10, unweighted: %d of %d pixels try a second lobe, at most %d solves"
	       " for it; 2 lobes in %d\n",
	       tried, DRAWS, most, two);
	CHECK(tried >= 40);
	CHECK(most <= 5);
	CHECK(two == 0);
	em_work_free(w);
}

/*
 * One small Gaussian (sigma 0.3-1.5 px) within 3 px of the monitor's top or
 * bottom edge, on the demo's sparse sweeps under honest noise (SNR 30-300),
 * fitted with and without its variance: the mirror ball's pixels that see
 * the monitor's edge. The one-lobe fit often ends narrower than a pixel,
 * where LM cannot move it (em_lobe_unfreeze), beside the truth (mirror ball
 * noisy (77,55): 11 px off, RSS 15x the truth's), and a second lobe took up
 * the rest: 45 of the 400 fits got 2 lobes when this was written (0 of 400
 * with the same lobes 100 px from the edge); with the one lobe refined
 * again from itself widened to a pixel before 2 are kept, 36. And 22 of the
 * 400 got no lobe: a second lobe beyond the edge, whose amplitude the sweeps
 * do not see, counted as one and left the amplitudes' 2 x 2 system singular
 * (both 0); with each lobe's light as the sweeps see it and the singular
 * system solved for one lobe, none, and 33 with 2 lobes. Most of those are
 * a line along the edge and a second lobe mostly beyond it (not fixed).
 */
static void test_edge_point(void)
{
	static float clean[3 * 400], y[3 * 400], var[3 * 400];
	struct em_opts o;
	struct em_work *w = sparse_setup(&o);
	if (!w)
		return;
	enum { DRAWS = 200 };
	int two[2] = { 0, 0 }, none[2] = { 0, 0 };
	for (int d = 0; d < DRAWS; d++) {
		struct rng r;
		rng_seed(&r, 9900 + (uint64_t)d);
		double sg = 0.3 + 1.2 * rng_uniform(&r);
		struct tlobe l = { { 0.8, 0.7, 0.6 }, 40 + 400 * rng_uniform(&r),
				   0.5 + 2.5 * rng_uniform(&r), sg, sg * (0.3 + 0.7 * rng_uniform(&r)),
				   3 * rng_uniform(&r) };
		if (d & 1)
			l.v = MH - l.v;
		synth(&plan, &l, 1, clean, 0, 1);
		honest_noise(clean, y, var, 30 * pow(10, rng_uniform(&r)), 0.1, &r);
		for (int v = 0; v < 2; v++) {
			struct em_fit f;
			CHECK_OK(em_fit_pixel_var(&ss, &o, w, y, v ? var : NULL, &f));
			none[v] += f.count == 0;
			two[v] += f.count == 2;
		}
	}
	printf("  a small lobe at the monitor's edge: 2 lobes in %d unweighted, %d weighted of %d;"
	       " none in %d, %d\n",
	       two[0], two[1], DRAWS, none[0], none[1]);
	CHECK(two[0] + two[1] <= 35);
	CHECK(none[0] + none[1] == 0);
	em_work_free(w);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_model_exact);
	RUN(test_single_oriented);
	RUN(test_subpixel_lobe);
	RUN(test_wide_lobe);
	RUN(test_edge_lobe);
	RUN(test_share_on_monitor);
	RUN(test_two_close_lobes);
	RUN(test_two_far_lobes);
	RUN(test_peak_on_plateau);
	RUN(test_no_overfit);
	RUN(test_weighted_shot_noise);
	RUN(test_weighted_no_signal);
	RUN(test_weighted_sparse_sweeps);
	RUN(test_weighted_width_unbiased);
	RUN(test_weighted_split_pair);
	RUN(test_weighted_cost);
	RUN(test_unweighted_cost);
	RUN(test_edge_point);
	RUN(test_four_directions);
	RUN(test_saturated_and_dark);
	RUN(test_sweepset_errors);
	RUN(test_random_single);
	RUN(test_bounds);
	RUN(test_run_capture_set);
	RUN(test_run_ring);
	RUN(test_read_old_matte);
	RUN(test_run_footprint);
	RUN(test_run_footprint_wide);
	RUN(test_run_variance);
	em_sweepset_free(&ss);
	return check_done();
}
