/*
 * Unit tests of workers/pca: rank selection against the RMS bound (per block
 * and global), constant and single-light blocks, relighting in coefficient
 * space (eq. 6) against reconstruct-then-relight, pca.bin round trip and
 * corruption detection, the noise floor (a low-rank signal plus known noise
 * gets the signal's rank).
 */
#include "tests/unit/check.h"

#include <math.h>

#include <sys/stat.h>

#include "daemon/spool.h"
#include "lib/capture_set.h"
#include "lib/exrio.h"
#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/sensor.h"
#include "workers/hdr.h"
#include "workers/pca.h"

#define W 61 /* not a multiple of 8: partial blocks */
#define H 48
#define N 44

static struct vt_image img[N];

/*
 * Light images: smooth diffuse shading of 3 light-dependent factors, plus a
 * specular highlight that moves with the light (full rank, small), plus noise.
 * Block (2, 2) is constant over the lights; block (5, 1) is lit by image 7 only.
 */
static void make_images(double noise)
{
	struct rng r;
	rng_seed(&r, 9);
	for (size_t j = 0; j < N; j++) {
		img_alloc(&img[j], W, H, 3, NULL);
		double f[3] = { 0.5 + 0.4 * cos(0.3 * j), 0.3 + 0.2 * sin(0.7 * j), 0.1 * (j % 4) };
		double hx = 10 + (double)(j % 11) * 4, hy = 10 + (double)(j / 11) * 8;
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++)
				for (int c = 0; c < 3; c++) {
					double v = f[0] * (0.6 + 0.3 * sin(0.1 * x + c)) +
						   f[1] * (0.4 + 0.2 * cos(0.13 * y)) +
						   f[2] * (0.5 + 0.5 * ((x + y) % 7) / 7.0);
					double d2 = (x - hx) * (x - hx) + (y - hy) * (y - hy);
					v += 0.05 * exp(-d2 / 8);
					v += noise * rng_normal(&r);
					size_t bx = x / 8, by = y / 8;
					if (bx == 2 && by == 2)
						v = 0.42 + 0.01 * c;
					if (bx == 5 && by == 1)
						v = j == 7 ? 0.3 + 0.01 * (x + y) : 0;
					img[j].data[(y * W + x) * 3 + c] = (float)v;
				}
	}
}

static void free_images(void)
{
	for (size_t j = 0; j < N; j++)
		img_free(&img[j]);
}

static struct pca_block *find(struct pca_model *m, uint32_t bx, uint32_t by)
{
	for (size_t b = 0; b < m->n_blocks; b++)
		if (m->block[b].bx == bx && m->block[b].by == by)
			return &m->block[b];
	return NULL;
}

/* RMS error of the reconstruction over the stored blocks, from the images. */
static double true_rms(struct pca_model *m, double *worst_block)
{
	double se = 0;
	size_t cnt = 0;
	*worst_block = 0;
	struct vt_image rec[N];
	for (size_t j = 0; j < N; j++)
		pca_reconstruct(m, j, &rec[j], NULL);
	for (size_t b = 0; b < m->n_blocks; b++) {
		double bse = 0;
		size_t bc = 0;
		for (size_t j = 0; j < N; j++)
			for (size_t y = m->block[b].by * 8; y < m->block[b].by * 8 + 8 && y < H; y++)
				for (size_t x = m->block[b].bx * 8; x < m->block[b].bx * 8 + 8 && x < W;
				     x++)
					for (int c = 0; c < 3; c++) {
						double d = rec[j].data[(y * W + x) * 3 + c] -
							   img[j].data[(y * W + x) * 3 + c];
						bse += d * d;
						bc++;
					}
		se += bse;
		cnt += bc;
		*worst_block = fmax(*worst_block, sqrt(bse / bc));
	}
	for (size_t j = 0; j < N; j++)
		img_free(&rec[j]);
	return sqrt(se / cnt);
}

static void test_bound_per_block(void)
{
	struct pca_model m;
	struct vt_err err = { "" };
	make_images(0.002);
	CHECK_OK(pca_fit(img, N, NULL, NULL, NULL, NULL, &m, &err));
	double worst, rms = true_rms(&m, &worst);
	printf("  per block: %zu blocks, mean k %.2f, RMS %.5f (bound %.5f, worst block %.5f), "
	       "compression %.1fx\n",
	       m.n_blocks, pca_mean_k(&m), rms, m.rms_bound, worst, pca_compression_ratio(&m));
	CHECK(m.n_blocks == 8 * 6);
	CHECK(worst <= m.rms_bound * 1.0001);
	CHECK(rms <= m.rms_bound);
	CHECK_NEAR(rms, m.rms_error, 1e-3 * m.rms_bound);
	CHECK(pca_mean_k(&m) <= 6);
	CHECK(pca_compression_ratio(&m) > 4);
	/* constant block: k = 0 and exact */
	struct pca_block *c = find(&m, 2, 2);
	CHECK(c && c->k == 0 && c->rms_error < 1e-6);
	/* a block lit by one light only: rank 1, exact */
	struct pca_block *one = find(&m, 5, 1);
	CHECK(one && one->k == 1 && one->rms_error < 1e-6);
	pca_free(&m);
	free_images();
}

static void test_bound_global(void)
{
	struct pca_model m, mb;
	struct pca_opts o;
	pca_opts_default(&o);
	make_images(0.002);
	CHECK_OK(pca_fit(img, N, NULL, NULL, NULL, &o, &mb, NULL));
	o.global_budget = true;
	CHECK_OK(pca_fit(img, N, NULL, NULL, NULL, &o, &m, NULL));
	double worst, rms = true_rms(&m, &worst);
	printf("  global: mean k %.2f (per block %.2f), RMS %.5f (bound %.5f)\n", pca_mean_k(&m),
	       pca_mean_k(&mb), rms, m.rms_bound);
	CHECK(rms <= m.rms_bound);
	CHECK(pca_mean_k(&m) <= pca_mean_k(&mb));
	pca_free(&m);
	pca_free(&mb);
	free_images();
}

/* eq. 6 in coefficient space equals reconstruct-then-relight to 1e-6 relative. */
static void test_relight(void)
{
	struct pca_model m;
	struct vt_image out, rec;
	double w[3 * N];
	struct rng r;
	rng_seed(&r, 4);
	for (size_t j = 0; j < 3 * N; j++)
		w[j] = rng_uniform(&r);
	make_images(0.002);
	CHECK_OK(pca_fit(img, N, NULL, NULL, NULL, NULL, &m, NULL));
	CHECK_OK(pca_relight(&m, w, &out, NULL));
	static double ref[W * H * 3];
	memset(ref, 0, sizeof(ref));
	for (size_t j = 0; j < N; j++) {
		CHECK_OK(pca_reconstruct(&m, j, &rec, NULL));
		for (size_t i = 0; i < W * H * 3; i++)
			ref[i] += w[3 * j + i % 3] * rec.data[i];
		img_free(&rec);
	}
	double worst = 0, scale = 0;
	for (size_t i = 0; i < W * H * 3; i++)
		scale = fmax(scale, fabs(ref[i]));
	for (size_t i = 0; i < W * H * 3; i++)
		worst = fmax(worst, fabs(out.data[i] - ref[i]) / scale);
	printf("  relight: max relative difference %.2g\n", worst);
	CHECK(worst < 1e-6);
	img_free(&out);
	pca_free(&m);
	free_images();
}

static void test_mask_and_file(void)
{
	struct pca_model m, m2;
	struct vt_image mask;
	struct vt_err err = { "" };
	char path[512];
	make_images(0.002);
	img_alloc(&mask, W, H, 1, NULL);
	mask.data[20 * W + 20] = 1; /* block (2, 2) */
	mask.data[47 * W + 60] = 1; /* the partial corner block (7, 5) */
	int light[N];
	double rot[N];
	for (int j = 0; j < N; j++)
		light[j] = j % 4, rot[j] = 24.0 * (j / 4);
	CHECK_OK(pca_fit(img, N, light, rot, &mask, NULL, &m, &err));
	CHECK(m.n_blocks == 2);
	snprintf(path, sizeof(path), "%s/pca.bin", check_tmpdir());
	CHECK_OK(pca_write(path, &m, &err));
	CHECK_OK(pca_read(path, &m2, &err));
	CHECK(m2.n_blocks == 2 && m2.n_images == N && m2.width == W && m2.height == H);
	CHECK(m2.light[5] == 1 && m2.rotation_deg[9] == 48.0f);
	bool same = true;
	for (size_t b = 0; b < m.n_blocks; b++) {
		same &= m.block[b].k == m2.block[b].k && m.block[b].bx == m2.block[b].bx;
		same &= !memcmp(m.block[b].mean, m2.block[b].mean, PCA_DIM * sizeof(float));
		same &= !memcmp(m.block[b].coef, m2.block[b].coef,
				m.block[b].k * N * sizeof(float));
	}
	CHECK(same);
	pca_free(&m2);
	/* corrupt one byte of the last block's payload */
	FILE *f = fopen(path, "r+b");
	fseek(f, -5, SEEK_END);
	int ch = fgetc(f);
	fseek(f, -5, SEEK_END);
	fputc(ch ^ 0x40, f);
	fclose(f);
	CHECK(pca_read(path, &m2, &err) == -VT_ECORRUPT);
	CHECK(strstr(err.msg, "CRC mismatch") && strstr(err.msg, "(7, 5)"));
	/* truncated and foreign files */
	CHECK_OK(pca_write(path, &m, &err));
	CHECK(truncate(path, 100) == 0);
	CHECK(pca_read(path, &m2, &err) < 0);
	f = fopen(path, "wb");
	fputs("not a pca file, just some text of enough length to pass the size check....", f);
	fclose(f);
	CHECK(pca_read(path, &m2, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "magic") != NULL);
	/* valid CRCs around a written NaN or infinity: refused, naming block and part */
	const char *part[3] = {"mean", "component", "coefficient"};
	for (int p = 0; p < 3; p++) {
		float *v = p == 0 ? m.block[1].mean : p == 1 ? m.block[1].pc : m.block[1].coef;
		float save = v[3];
		if (p && !m.block[1].k)
			continue;
		v[3] = p == 1 ? INFINITY : NAN;
		CHECK_OK(pca_write(path, &m, &err));
		v[3] = save;
		CHECK(pca_read(path, &m2, &err) == -VT_ECORRUPT);
		CHECK(strstr(err.msg, "non-finite") && strstr(err.msg, part[p]) &&
		      strstr(err.msg, "(7, 5)"));
	}
	pca_free(&m);
	img_free(&mask);
	free_images();
}

static bool same_model(const struct pca_model *a, const struct pca_model *b)
{
	if (a->n_blocks != b->n_blocks || a->mean_radiance != b->mean_radiance)
		return false;
	for (size_t i = 0; i < a->n_blocks; i++) {
		const struct pca_block *x = &a->block[i], *y = &b->block[i];
		if (x->bx != y->bx || x->by != y->by || x->k != y->k ||
		    memcmp(x->mean, y->mean, PCA_DIM * sizeof(float)) ||
		    memcmp(x->pc, y->pc, x->k * PCA_DIM * sizeof(float)) ||
		    memcmp(x->coef, y->coef, x->k * N * sizeof(float)))
			return false;
	}
	return true;
}

/*
 * The stage over a capture set reads bands of rows (here the 16-row tiles of
 * float EXRs), never whole images, and gives the in-memory fit's model bit
 * for bit. The top rows are 20x brighter than the rest, so the provisional
 * bound of the second band (half the first band's mean radiance) is laxer
 * than the final one, and that band's noise (RMS between the two) needs more
 * components than provisionally kept: its blocks are redone in a second read
 * of that band alone, and every block is still within the bound.
 */
static void test_bands_and_redo(void)
{
	static const char *const rgb[3] = { "R", "G", "B" };
	struct exrio_write_opts wo = { true, 16, 16, false, EXRIO_ZIP };
	struct pca_model mem, band, g1, g2;
	struct pca_opts o;
	struct capture_set cs;
	struct vt_err err = { "" };
	char dir[400], path[512];
	make_images(0.002);
	struct rng r;
	rng_seed(&r, 12);
	for (size_t j = 0; j < N; j++) {
		for (size_t p = 0; p < 16 * W * 3; p++) /* rows 0..15 */
			img[j].data[p] *= 20;
		for (size_t p = 16 * W * 3; p < 32 * W * 3; p++) /* rows 16..31: noise near the bound */
			img[j].data[p] += (float)(0.045 * rng_normal(&r));
	}
	snprintf(dir, sizeof(dir), "%s/bands", check_tmpdir());
	CHECK(!mkdir(dir, 0755));
	snprintf(path, sizeof(path), "%s/captures.json", dir);
	FILE *f = fopen(path, "w");
	CHECK(f != NULL);
	fprintf(f, "{\"format\": \"vitrine-capture-set\", \"version\": 1, \"camera\": "
		   "{\"width\": %d, \"height\": %d}, \"monitors\": [{\"name\": \"back\", "
		   "\"width_px\": 96, \"height_px\": 80}], \"images\": [", W, H);
	for (size_t j = 0; j < N; j++) {
		fprintf(f, "%s{\"file\": \"l%02zu.exr\", \"kind\": \"light\", \"light\": %zu, "
			   "\"rotation_deg\": %zu}", j ? ", " : "", j, j % 4, 24 * (j / 4));
		snprintf(path, sizeof(path), "%s/l%02zu.exr", dir, j);
		CHECK_OK(exrio_write(path, &img[j], rgb, &wo, &err));
	}
	fprintf(f, "]}\n");
	fclose(f);
	CHECK_OK(cs_load(dir, &cs, &err));
	int light[N];
	double rot[N];
	for (size_t j = 0; j < N; j++)
		light[j] = (int)(j % 4), rot[j] = 24.0 * (double)(j / 4);
	CHECK_OK(pca_fit(img, N, light, rot, NULL, NULL, &mem, &err));
	CHECK_OK(pca_run(&cs, NULL, NULL, &band, &err));
	double worst, rms = true_rms(&band, &worst);
	printf("  bands: %zu rows (%zu bytes), %zu band reads, %zu blocks redone, mean k %.2f, "
	       "worst block %.5f (bound %.5f)\n",
	       band.band_rows, band.band_bytes, band.band_reads, band.n_redone, pca_mean_k(&band),
	       worst, band.rms_bound);
	CHECK(band.band_rows == 16);
	CHECK(band.band_bytes == (size_t)N * 16 * W * 3 * sizeof(float));
	CHECK(band.n_redone > 0);             /* the first band's provisional k was too small */
	CHECK(band.band_reads > (H + 15) / 16); /* ... so its band was read again */
	CHECK(same_model(&mem, &band));
	CHECK(worst <= band.rms_bound * (1 + 1e-6) && rms <= band.rms_bound);
	/* the global budget (values pass, components pass) through bands too */
	pca_opts_default(&o);
	o.global_budget = true;
	CHECK_OK(pca_fit(img, N, light, rot, NULL, &o, &g1, &err));
	CHECK_OK(pca_run(&cs, NULL, &o, &g2, &err));
	CHECK(same_model(&g1, &g2));
	CHECK(g2.band_reads == 2 * ((H + 15) / 16));
	pca_free(&mem);
	pca_free(&band);
	pca_free(&g1);
	pca_free(&g2);
	cs_free(&cs);
	free_images();
}

/*
 * Noise floor: a rank-3 signal (mean radiance ~1, bound B = 0.01) plus
 * white noise, sigma = 3 B in the left half (blocks 0-3), 0.2 B in the right
 * half, where the signal has a weak 4th component (RMS 1.8 B). By the bound
 * alone the left half's noise is incompressible and most of it is kept (k
 * near n); with the per-pixel noise variance every left block gets the
 * signal's rank, 3, nearer the noise-free signal than the data is, and every
 * right block keeps its 4th component (k = 4, within B). One floor for the
 * view (noise_rms = 3 B) gets the left half right but drops the right half's
 * 4th component (k = 3, over B there). A floor below B changes nothing.
 */
static void test_noise_floor(void)
{
	static struct vt_image truth[N];
	struct vt_image var;
	struct pca_model m;
	struct pca_opts o;
	struct vt_err err = { "" };
	struct rng r;
	const double sl = 0.03, sr = 0.002;
	rng_seed(&r, 17);
	img_alloc(&var, W, H, 1, NULL);
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++)
			var.data[y * W + x] = (float)(x < 32 ? sl * sl : sr * sr);
	for (size_t j = 0; j < N; j++) {
		double a[4];
		for (int i = 0; i < 4; i++)
			a[i] = rng_uniform(&r) - 0.5;
		img_alloc(&img[j], W, H, 3, NULL);
		img_alloc(&truth[j], W, H, 3, NULL);
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++)
				for (int c = 0; c < 3; c++) {
					double v = 1 + a[0] * 0.3 * sin(0.4 * x + c) +
						   a[1] * 0.3 * cos(0.35 * y - c) +
						   a[2] * 0.3 * sin(0.3 * (x + 2.0 * y) + 0.5 * c);
					if (x >= 32)
						v += a[3] * 0.09 * cos(0.5 * (2.0 * x - y) + c);
					truth[j].data[(y * W + x) * 3 + c] = (float)v;
					v += (x < 32 ? sl : sr) * rng_normal(&r);
					img[j].data[(y * W + x) * 3 + c] = (float)v;
				}
	}
	/* runs: no floor, one floor sl, the variance image, the variance image + global budget */
	for (int run = 0; run < 4; run++) {
		static const char *const name[4] = { "off", "noise_rms = 3 B", "variance image",
						      "variance image, global" };
		pca_opts_default(&o);
		o.noise_rms = run == 1 ? sl : 0;
		o.noise_var = run >= 2 ? &var : NULL;
		o.global_budget = run == 3;
		CHECK_OK(pca_fit(img, N, NULL, NULL, NULL, &o, &m, &err));
		double se[2] = { 0 }, cnt[2] = { 0 }, kl = 0, kr = 0, worst[2] = { 0 };
		size_t nl = 0, nr = 0, left3 = 0, right4 = 0;
		for (size_t j = 0; j < N; j++) {
			struct vt_image rec;
			CHECK_OK(pca_reconstruct(&m, j, &rec, NULL));
			for (size_t i = 0; i < W * H * 3; i++) {
				double d = rec.data[i] - truth[j].data[i];
				int right = (i / 3) % W >= 32;
				se[right] += d * d;
				cnt[right]++;
			}
			img_free(&rec);
		}
		for (size_t b = 0; b < m.n_blocks; b++) {
			const struct pca_block *bl = &m.block[b];
			int right = bl->bx >= 4;
			worst[right] = fmax(worst[right], bl->rms_error);
			if (right)
				kr += bl->k, nr++, right4 += bl->k == 4;
			else
				kl += bl->k, nl++, left3 += bl->k == 3;
		}
		double tl = sqrt(se[0] / cnt[0]), tr = sqrt(se[1] / cnt[1]);
		printf("  noise floor %s: mean k left %.2f (%zu of %zu at 3), right %.2f (%zu of %zu at 4); "
		       "worst block RMS vs data left %.4f, right %.4f (B %.4f); vs truth left %.4f, "
		       "right %.4f; floor RMS %.4f\n",
		       name[run], kl / nl, left3, nl, kr / nr, right4, nr, worst[0], worst[1],
		       m.rms_bound, tl, tr, m.noise_rms);
		CHECK(m.rms_bound > 0.009 && m.rms_bound < 0.011); /* B = 1 % of ~1 */
		double B = m.rms_bound;
		switch (run) {
		case 0: /* the bound, by fitting the noise */
			CHECK(fmax(worst[0], worst[1]) <= B * (1 + 1e-6));
			CHECK(kl / nl > 20);
			CHECK(tl > 0.8 * sl);
			CHECK(m.noise_rms == 0);
			break;
		case 1:
			CHECK(left3 == nl);
			CHECK(worst[0] <= sl * (1 + 1e-6) && worst[1] <= sl * (1 + 1e-6));
			CHECK(tl < 0.5 * sl);
			CHECK(kr / nr < 3.5 && worst[1] > B); /* the weak component lost */
			CHECK_NEAR(m.noise_rms, sl, 1e-9);
			break;
		case 2:
			CHECK(left3 == nl && right4 == nr); /* the signal's rank, every block */
			CHECK(worst[0] <= sl * (1 + 1e-6) && worst[1] <= B * (1 + 1e-6));
			CHECK(tl < 0.5 * sl && tr < B);
			CHECK(m.noise_rms > 0.6 * sl && m.noise_rms < 0.8 * sl); /* 4 of 8 block columns */
			break;
		default: { /* the view's budget: the mean of max(B^2, sigma^2) */
			double t2 = 0;
			for (size_t p = 0; p < W * H; p++)
				t2 += fmax(B * B, var.data[p]);
			CHECK(m.rms_error <= sqrt(t2 / (W * H)) * (1 + 1e-6));
			CHECK(m.rms_error > sqrt(t2 / (W * H)) * 0.8);
			CHECK(tl < 0.5 * sl);
			break;
		}
		}
		pca_free(&m);
	}
	/* a floor below the bound on noise-free images: the same ranks (the
	 * noise's allowance takes no component the signal carries above B) */
	struct pca_model m0;
	pca_opts_default(&o);
	CHECK_OK(pca_fit(truth, N, NULL, NULL, NULL, &o, &m0, NULL));
	o.noise_rms = 0.5 * m0.rms_bound;
	CHECK_OK(pca_fit(truth, N, NULL, NULL, NULL, &o, &m, NULL));
	size_t same = 0;
	for (size_t b = 0; b < m.n_blocks; b++)
		same += m.block[b].k == m0.block[b].k;
	CHECK(same == m0.n_blocks);
	pca_free(&m);
	pca_free(&m0);
	/* bad floors */
	o.noise_rms = -1;
	CHECK(pca_fit(img, N, NULL, NULL, NULL, &o, &m, &err) == -VT_ERANGE);
	o.noise_rms = NAN;
	CHECK(pca_fit(img, N, NULL, NULL, NULL, &o, &m, &err) == -VT_ERANGE);
	o.noise_rms = 0;
	o.noise_var = &var;
	var.data[5] = -1;
	CHECK(pca_fit(img, N, NULL, NULL, NULL, &o, &m, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, "noise variance") != NULL);
	img_free(&var);
	img_alloc(&var, W - 1, H, 1, NULL);
	CHECK(pca_fit(img, N, NULL, NULL, NULL, &o, &m, &err) == -VT_EFORMAT);
	img_free(&var);
	for (size_t j = 0; j < N; j++)
		img_free(&truth[j]);
	free_images();
}

/*
 * The rank against heavy noise: a rank-3 signal with a 4th component of
 * RMS ~3.5 B (above the bound: the noise-free fit keeps it) under white
 * noise of 10 B per value, its variance given. The rank aims at the signal
 * error the bound allows plus what the noise puts in the discarded
 * directions (mean and 3 sd), so the 4th component, whose energy is far above
 * the noise's spread, is kept (k = 4) and no noise component is (k <= 4);
 * max(B, noise) as the residual's target dropped it (k = 4 in 7 of the 42
 * full blocks when this was written; this rule: 40).
 */
static void test_noise_rank_heavy(void)
{
	struct vt_image var;
	struct pca_model m;
	struct pca_opts o;
	struct vt_err err = { "" };
	struct rng r;
	const double s = 0.1; /* 10 B at mean radiance ~1 */
	rng_seed(&r, 29);
	img_alloc(&var, W, H, 1, NULL);
	for (size_t p = 0; p < W * H; p++)
		var.data[p] = (float)(s * s);
	for (size_t j = 0; j < N; j++) {
		double a[4];
		for (int i = 0; i < 4; i++)
			a[i] = rng_uniform(&r) - 0.5;
		img_alloc(&img[j], W, H, 3, NULL);
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++)
				for (int c = 0; c < 3; c++) {
					double v = 1 + a[0] * 0.3 * sin(0.4 * x + c) +
						   a[1] * 0.3 * cos(0.35 * y - c) +
						   a[2] * 0.3 * sin(0.3 * (x + 2.0 * y) + 0.5 * c) +
						   a[3] * 0.17 * cos(0.5 * (2.0 * x - y) + c);
					img[j].data[(y * W + x) * 3 + c] = (float)(v + s * rng_normal(&r));
				}
	}
	pca_opts_default(&o);
	o.noise_var = &var;
	CHECK_OK(pca_fit(img, N, NULL, NULL, NULL, &o, &m, &err));
	size_t at4 = 0, over4 = 0, full = 0;
	for (size_t b = 0; b < m.n_blocks; b++) {
		if (m.block[b].bx == W / 8) /* the partial column: fewer rows */
			continue;
		full++;
		at4 += m.block[b].k == 4;
		over4 += m.block[b].k > 4;
	}
	printf("  noise 10 B, 4th component ~3.5 B: %zu of %zu full blocks at k = 4, %zu above; mean k %.2f\n",
	       at4, full, over4, pca_mean_k(&m));
	CHECK(at4 >= full - 2 && over4 == 0);
	pca_free(&m);
	for (size_t j = 0; j < N; j++)
		img_free(&img[j]);
	img_free(&var);
}

static void test_errors(void)
{
	struct pca_model m;
	struct vt_err err = { "" };
	make_images(0);
	CHECK(pca_fit(img, 0, NULL, NULL, NULL, NULL, &m, &err) == -VT_EMISSING);
	img[3].data[100] = NAN;
	CHECK(pca_fit(img, N, NULL, NULL, NULL, NULL, &m, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, "image 3") != NULL);
	img[3].data[100] = 0.1f;
	struct vt_image keep = img[5];
	img_alloc(&img[5], W, H - 1, 3, NULL);
	CHECK(pca_fit(img, N, NULL, NULL, NULL, NULL, &m, &err) == -VT_EFORMAT);
	img_free(&img[5]);
	img[5] = keep;
	free_images();
}

/*
 * The noise floor fed by the merge (issue 16): a rank-3 signal (a mean and
 * three light-dependent factors) through scansim's sensor, 4-exposure
 * brackets, the inverse-variance HDR merge, written as a spool writes a
 * capture (radiance, flags, variance); pca_run with the default options
 * reads the variance channels and every block gets k = 3, but the one where
 * image 5 holds a lamp's highlight saturated in every exposure (radiance 50
 * at (10, 10)): k = 4 there, the highlight is signal, and its variance (the
 * square of its lower bound) is no noise floor. With the floor off
 * (noise_from_captures false) the same captures are fitted to the bound,
 * and the noise (about 3x the bound) is kept as components.
 */
static void test_noise_from_merge(void)
{
	static const double bracket[4] = { 2, 8, 32, 128 };
	struct rig rig;
	struct vt_err err = { "" };
	struct capture_set cs;
	char dir[400], path[512];
	CHECK_OK(rig_load("etc/rig-sim.json", &rig, &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	const struct rig_camera *cam = &rig.cam[0];
	snprintf(dir, sizeof(dir), "%s/merged", check_tmpdir());
	CHECK(!mkdir(dir, 0755));
	snprintf(path, sizeof(path), "%s/captures.json", dir);
	FILE *f = fopen(path, "w");
	CHECK(f != NULL);
	if (!f)
		return;
	fprintf(f, "{\"format\": \"vitrine-capture-set\", \"version\": 1, \"camera\": "
		   "{\"width\": %d, \"height\": %d}, \"monitors\": [{\"name\": \"back\", "
		   "\"width_px\": 96, \"height_px\": 80}], \"images\": [", W, H);
	struct rng r;
	rng_seed(&r, 23);
	double e2 = 0, L0 = 0.01;
	size_t ne = 0;
	for (size_t j = 0; j < N; j++) {
		struct vt_image rad, dn[4], merged, var, flags;
		struct hdr_exposure ex[4];
		double a[3];
		for (int i = 0; i < 3; i++)
			a[i] = rng_uniform(&r) - 0.5;
		img_alloc(&rad, W, H, 3, NULL);
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++)
				for (int c = 0; c < 3; c++)
					rad.data[(y * W + x) * 3 + c] =
						(float)(L0 * (1 + a[0] * 0.6 * sin(0.4 * x + c) +
							      a[1] * 0.6 * cos(0.35 * y - c) +
							      a[2] * 0.6 * sin(0.3 * (x + 2.0 * y) + 0.5 * c)));
		if (j == 5)
			for (int c = 0; c < 3; c++)
				rad.data[(10 * W + 10) * 3 + c] = 50;
		for (int e = 0; e < 4; e++) {
			struct sensor_shot sh = { .exposure_ms = bracket[e], .gain = 1, .noise = true,
						  .seed = rng_hash(31, j * 4 + (uint64_t)e) };
			CHECK_OK(sensor_expose(cam, &rad, &sh, &dn[e], &err));
			ex[e] = (struct hdr_exposure){ &dn[e], bracket[e], 1 };
		}
		CHECK_OK(hdr_merge_var(cam, ex, 4, NULL, &merged, &var, &flags, &err));
		for (size_t i = 0; i < img_count(&rad); i++) {
			if (rad.data[i] > 1)
				continue; /* the highlight: a lower bound, not noise */
			double d = merged.data[i] - rad.data[i];
			e2 += d * d, ne++;
		}
		fprintf(f, "%s{\"file\": \"l%02zu.exr\", \"kind\": \"light\", \"light\": %zu, "
			   "\"rotation_deg\": %zu}", j ? ", " : "", j, j % 4, 24 * (j / 4));
		snprintf(path, sizeof(path), "%s/l%02zu.exr", dir, j);
		CHECK_OK(spool_write_capture(path, &merged, &var, &flags, 16, NULL, &err));
		for (int e = 0; e < 4; e++)
			img_free(&dn[e]);
		img_free(&rad);
		img_free(&merged);
		img_free(&var);
		img_free(&flags);
	}
	fprintf(f, "]}\n");
	fclose(f);
	CHECK_OK(cs_load(dir, &cs, &err));
	struct pca_opts o;
	pca_opts_default(&o);
	for (int floor = 1; floor >= 0; floor--) {
		struct pca_model m;
		o.noise_from_captures = floor;
		CHECK_OK(pca_run(&cs, NULL, &o, &m, &err));
		size_t at3 = 0, hl = 0;
		for (size_t b = 0; b < m.n_blocks; b++) {
			if (m.block[b].bx == 1 && m.block[b].by == 1)
				hl = m.block[b].k; /* the highlight's block */
			else
				at3 += m.block[b].k == 3;
		}
		printf("  merged captures, floor %s: mean k %.2f, %zu of %zu other blocks at 3, the "
		       "highlight's %zu; noise RMS %.3g (merge against truth %.3g), bound %.3g\n",
		       floor ? "on" : "off", pca_mean_k(&m), at3, m.n_blocks - 1, hl, m.noise_rms,
		       sqrt(e2 / (double)ne), m.rms_bound);
		CHECK(m.noise_from_captures == (bool)floor);
		if (floor) {
			CHECK(at3 == m.n_blocks - 1);
			CHECK(hl == 4);
			/* the floor is the merge's variance, honest against the truth */
			CHECK(m.noise_rms > 0.85 * sqrt(e2 / (double)ne) &&
			      m.noise_rms < 1.15 * sqrt(e2 / (double)ne));
		} else {
			CHECK(m.noise_rms == 0);
			CHECK(pca_mean_k(&m) > 6);
		}
		pca_free(&m);
	}
	cs_free(&cs);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_bound_per_block);
	RUN(test_bound_global);
	RUN(test_relight);
	RUN(test_mask_and_file);
	RUN(test_bands_and_redo);
	RUN(test_noise_floor);
	RUN(test_noise_rank_heavy);
	RUN(test_noise_from_merge);
	RUN(test_errors);
	return check_done();
}
