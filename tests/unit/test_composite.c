/*
 * Unit tests of workers/composite: per-pixel lobe masses against brute-force
 * sub-sampled integration (sub-pixel, oriented, wide and edge-cut lobes), and
 * the whole chain — sweeps synthesised from known lobes, fitted by envmatte,
 * composited against held-out backdrops — against the true transport.
 */
#include "tests/unit/check.h"

#include <math.h>

#include "lib/rng.h"
#include "workers/composite.h"
#include "workers/envmatte.h"

#define MW 480
#define MH 270

static struct vt_image texture, smooth;

/* High-frequency texture (random pixels, checker) and a smooth natural-ish image. */
static void make_backdrops(void)
{
	struct rng r;
	rng_seed(&r, 21);
	img_alloc(&texture, MW, MH, 3, NULL);
	img_alloc(&smooth, MW, MH, 3, NULL);
	for (size_t y = 0; y < MH; y++)
		for (size_t x = 0; x < MW; x++)
			for (int c = 0; c < 3; c++) {
				img_px(&texture, x, y)[c] =
					(float)(((x / 3 + y / 3) & 1) * 0.5 + 0.5 * rng_uniform(&r));
				img_px(&smooth, x, y)[c] =
					(float)(0.5 + 0.3 * sin(0.02 * x + c) * cos(0.03 * y) +
						0.1 * sin(0.11 * (x + y)));
			}
}

static void lobe_cov(const struct em_lobe *l, double *uu, double *vv, double *uv)
{
	double c = cos(l->theta), s = sin(l->theta);
	double a2 = l->sigma_major * l->sigma_major, b2 = l->sigma_minor * l->sigma_minor;
	*uu = a2 * c * c + b2 * s * s;
	*vv = a2 * s * s + b2 * c * c;
	*uv = (a2 - b2) * c * s;
}

/* Brute force: mass of pixel (i, j) by q x q midpoint sub-samples of the density. */
static double brute_mass(const struct em_lobe *l, long i, long j, int q)
{
	double uu, vv, uv;
	lobe_cov(l, &uu, &vv, &uv);
	double det = uu * vv - uv * uv, m = 0;
	for (int a = 0; a < q; a++)
		for (int b = 0; b < q; b++) {
			double du = i + (a + 0.5) / q - l->u, dv = j + (b + 0.5) / q - l->v;
			m += exp(-0.5 * (vv * du * du - 2 * uv * du * dv + uu * dv * dv) / det);
		}
	return m / (q * q) / (2 * M_PI * sqrt(det));
}

/* Brute-force composite of one lobe against B. */
static void brute_comp(const struct em_lobe *l, const struct vt_image *B, double out[3])
{
	double uu, vv, uv;
	lobe_cov(l, &uu, &vv, &uv);
	double ru = 7 * sqrt(uu) + 2, rv = 7 * sqrt(vv) + 2;
	int q = l->sigma_minor < 0.5 ? 64 : l->sigma_minor < 3 ? 16 : 3;
	out[0] = out[1] = out[2] = 0;
	for (long j = (long)fmax(0, floor(l->v - rv)); j < (long)fmin(MH, ceil(l->v + rv)); j++)
		for (long i = (long)fmax(0, floor(l->u - ru)); i < (long)fmin(MW, ceil(l->u + ru));
		     i++) {
			double m = brute_mass(l, i, j, q);
			const float *p = img_px(B, (size_t)i, (size_t)j);
			for (int c = 0; c < 3; c++)
				out[c] += l->a[c] * m * p[c];
		}
}

static void test_lobe_integrals(void)
{
	struct comp_backdrop bt, bs;
	make_backdrops();
	CHECK_OK(comp_backdrop_init(&bt, &texture, NULL));
	CHECK_OK(comp_backdrop_init(&bs, &smooth, NULL));
	struct em_lobe cases[] = {
		{ { 1, 1, 1 }, 100.93, 50.02, 0.2, 0.2, 0 },      /* mirror, at a pixel corner */
		{ { 1, 1, 1 }, 200.5, 100.5, 0.05, 0.05, 0 },     /* far below a pixel */
		{ { 1, 1, 1 }, 150.3, 120.8, 1.5, 0.5, 0.6 },     /* narrow, oriented */
		{ { 1, 1, 1 }, 240.0, 135.0, 6, 2.5, -0.4 },      /* glass */
		{ { 1, 1, 1 }, 240.0, 135.0, 150, 110, 0.2 },     /* frosted, cut by the edges */
		{ { 1, 1, 1 }, 1.2, 200.0, 3, 3, 0 },             /* cut by the left edge */
	};
	for (size_t k = 0; k < sizeof(cases) / sizeof(cases[0]); k++) {
		struct em_fit f = { 1, { cases[k] }, 0, false, false, { 0 } };
		for (int b = 0; b < 2; b++) {
			double got[3], want[3];
			comp_lobes(b ? &bs : &bt, &f, got);
			brute_comp(&cases[k], b ? &smooth : &texture, want);
			double rel = fabs(got[0] - want[0]) / fmax(want[0], 1e-9);
			if (!(rel < 2e-3))
				printf("  case %zu backdrop %d: %.6g vs %.6g (%.2g)\n", k, b, got[0],
				       want[0], rel);
			CHECK(rel < 2e-3);
		}
	}
	/* a sub-pixel lobe keeps its whole weight; an edge-cut one exactly its part */
	double tot = 0;
	for (long j = 45; j < 55; j++)
		for (long i = 95; i < 105; i++)
			tot += comp_lobe_mass(&cases[0], i, j);
	CHECK_NEAR(tot, 1.0, 1e-9);
	struct vt_image one;
	img_alloc(&one, MW, MH, 3, NULL);
	for (size_t i = 0; i < img_count(&one); i++)
		one.data[i] = 1;
	struct comp_backdrop b1;
	CHECK_OK(comp_backdrop_init(&b1, &one, NULL));
	struct em_fit f = { 1, { cases[5] }, 0, false, false, { 0 } };
	double got[3];
	comp_lobes(&b1, &f, got);
	CHECK_NEAR(got[0], 0.5 * erfc(-1.2 / 3 * M_SQRT1_2), 1e-5);
	comp_backdrop_free(&b1);
	img_free(&one);
	comp_backdrop_free(&bt);
	comp_backdrop_free(&bs);
	img_free(&texture);
	img_free(&smooth);
}

/* ---- the chain: synthesise sweeps, fit, composite, compare ---------------- */

struct tsweeps {
	size_t n;
	struct ems_sweep sw[400];
};

static void make_sweeps(struct tsweeps *t, double sigma)
{
	double r = M_SQRT1_2;
	struct { double du, dv; int cnt; double len; } g[3] = {
		{ 1, 0, 100, MW }, { 0, 1, 75, MH }, { r, r, 125, (MW + MH) * r } };
	t->n = 0;
	for (int k = 0; k < 3; k++)
		for (int i = 0; i < g[k].cnt; i++) {
			struct ems_sweep *s = &t->sw[t->n++];
			s->du = g[k].du;
			s->dv = g[k].dv;
			s->offset_px = (i + 0.5) * g[k].len / g[k].cnt;
			s->sigma2 = sigma * sigma;
			s->gain = 1;
		}
}

/* Exact response of a lobe to every sweep (pixel masses by brute force). */
static void synth(const struct tsweeps *t, const struct em_lobe *l, int nl, float *y)
{
	static double resp[400][3];
	memset(resp, 0, sizeof(resp));
	for (int q = 0; q < nl; q++) {
		double uu, vv, uv;
		lobe_cov(&l[q], &uu, &vv, &uv);
		double ru = 7 * sqrt(uu) + 2, rv = 7 * sqrt(vv) + 2;
		int sub = l[q].sigma_minor < 0.5 ? 32 : l[q].sigma_minor < 3 ? 8 : 2;
		for (long j = (long)fmax(0, floor(l[q].v - rv)); j < (long)fmin(MH, ceil(l[q].v + rv));
		     j++)
			for (long i = (long)fmax(0, floor(l[q].u - ru));
			     i < (long)fmin(MW, ceil(l[q].u + ru)); i++) {
				double m = brute_mass(&l[q], i, j, sub);
				if (m < 1e-13)
					continue;
				for (size_t k = 0; k < t->n; k++) {
					const struct ems_sweep *s = &t->sw[k];
					double d = (i + 0.5) * s->du + (j + 0.5) * s->dv - s->offset_px;
					double p = exp(-d * d / (2 * s->sigma2));
					for (int c = 0; c < 3; c++)
						resp[k][c] += l[q].a[c] * m * p;
				}
			}
	}
	for (size_t k = 0; k < t->n; k++)
		for (int c = 0; c < 3; c++)
			y[3 * k + c] = (float)resp[k][c];
}

static void test_fit_composite_psnr(void)
{
	struct tsweeps t;
	struct em_sweepset ss;
	struct em_opts o;
	struct vt_err err = { "" };
	make_backdrops();
	make_sweeps(&t, 6);
	CHECK_OK(em_sweepset_init(&ss, t.sw, t.n, MW, MH, &err));
	em_opts_default(&o);
	struct em_work *w = em_work_new(&ss);
	struct comp_backdrop bd[2];
	CHECK_OK(comp_backdrop_init(&bd[0], &texture, NULL));
	CHECK_OK(comp_backdrop_init(&bd[1], &smooth, NULL));
	/* pixels: mirror (sub-pixel, off-centre), glass, two lobes, edge, frosted */
	struct em_lobe px[][2] = {
		{ { { 0.9, 0.9, 0.9 }, 120.3, 60.8, 0.2, 0.2, 0 } },
		{ { { 0.9, 0.9, 0.9 }, 300.5, 180.5, 0.15, 0.1, 0.3 } },
		{ { { 0.8, 0.7, 0.6 }, 200.4, 100.2, 2.5, 1.2, 0.7 } },
		{ { { 0.6, 0.55, 0.5 }, 150, 80, 1.5, 1.5, 0 }, { { 0.08, 0.08, 0.08 }, 380, 220, 0.6, 0.6, 0 } },
		{ { { 0.7, 0.7, 0.7 }, 2.0, 130, 4, 3, 0 } },
		{ { { 0.5, 0.45, 0.4 }, 230, 140, 150, 110, 0.2 } },
	};
	int nls[] = { 1, 1, 1, 2, 1, 1 };
	static float y[3 * 400];
	for (int b = 0; b < 2; b++) {
		double se = 0, mx = 0;
		int n = 0;
		for (size_t p = 0; p < sizeof(nls) / sizeof(nls[0]); p++) {
			struct em_fit f;
			synth(&t, px[p], nls[p], y);
			CHECK_OK(em_fit_pixel(&ss, &o, w, y, &f));
			struct em_fit truth = { nls[p], { px[p][0], px[p][1] }, 0, false, false, { 0 } };
			double got[3], want[3];
			comp_lobes(&bd[b], &f, got);
			for (int c = 0; c < 3; c++) {
				want[c] = 0;
				for (int q = 0; q < nls[p]; q++) {
					struct em_lobe one = px[p][q];
					double v[3];
					brute_comp(&one, b ? &smooth : &texture, v);
					want[c] += v[c];
				}
			}
			(void)truth;
			for (int c = 0; c < 3; c++) {
				se += (got[c] - want[c]) * (got[c] - want[c]);
				mx = fmax(mx, want[c]);
				n++;
			}
			double psnr1 = 10 * log10(want[0] * want[0] /
						  ((got[0] - want[0]) * (got[0] - want[0]) + 1e-30));
			if (psnr1 < 38)
				printf("  pixel %zu backdrop %d: count %d, composite %.5f vs %.5f (%.1f dB)\n",
				       p, b, f.count, got[0], want[0], psnr1);
		}
		double psnr = 10 * log10(mx * mx / (se / n));
		printf("  fit + composite, backdrop %s: PSNR %.1f dB over %d values\n",
		       b ? "smooth" : "texture", psnr, n);
		CHECK(psnr >= 38);
	}
	comp_backdrop_free(&bd[0]);
	comp_backdrop_free(&bd[1]);
	em_work_free(w);
	em_sweepset_free(&ss);
	img_free(&texture);
	img_free(&smooth);
}

static void test_view(void)
{
	struct vt_image alpha, em, B, out;
	struct vt_err err = { "" };
	img_alloc(&alpha, 4, 2, 2, NULL);
	img_alloc(&em, 4, 2, EM_CHANNELS, NULL);
	img_alloc(&B, 16, 8, 3, NULL);
	for (size_t i = 0; i < img_count(&B); i++)
		B.data[i] = (float)(i % 7) / 7;
	for (size_t p = 0; p < 8; p++) {
		struct em_fit f = { 0 };
		float *px = em.data + p * EM_CHANNELS;
		if (p == 1) {
			f.count = 1;
			f.lobe[0] = (struct em_lobe){ { 0.5, 0.5, 0.5 }, 3.5, 2.5, 0.1, 0.1, 0 };
		}
		em_pack(&f, px);
		px[EM_CH_DU] = (float)(p % 4) * 4 + 0.5f;
		px[EM_CH_DV] = 4.5f;
		px[EM_CH_F] = 0.01f;
		alpha.data[2 * p] = p == 1 ? 0.75f : 0.0f;
	}
	em.data[5 * EM_CHANNELS + 18] = -1; /* D unknown */
	CHECK_OK(comp_view(&alpha, &em, &B, &out, &err));
	/* background pixel 0: B at (0.5, 4.5) = pixel (0, 4), plus F */
	CHECK_NEAR(img_px(&out, 0, 0)[0], img_px(&B, 0, 4)[0] + 0.01, 1e-6);
	/* pixel 1: 0.25 B(D) + 0.5 B(3, 2) + F */
	CHECK_NEAR(img_px(&out, 1, 0)[0],
		   0.25 * img_px(&B, 4, 4)[0] + 0.5 * img_px(&B, 3, 2)[0] + 0.01, 1e-6);
	CHECK_NEAR(img_px(&out, 1, 1)[0], 0.01, 1e-6);
	for (size_t i = 0; i < img_count(&out); i++)
		CHECK(isfinite(out.data[i]));
	img_free(&out);
	struct vt_image small;
	img_alloc(&small, 3, 2, 2, NULL);
	CHECK(comp_view(&small, &em, &B, &out, &err) == -VT_EFORMAT);
	img_free(&small);
	B.data[5] = NAN;
	CHECK(comp_view(&alpha, &em, &B, &out, &err) == -VT_ERANGE);
	img_free(&alpha);
	img_free(&em);
	img_free(&B);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_lobe_integrals);
	RUN(test_fit_composite_psnr);
	RUN(test_view);
	return check_done();
}
