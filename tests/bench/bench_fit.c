/*
 * bench_fit — helpers for tests/bench/bench_fit.sh (the fitting stages'
 * speed-against-error table, DESIGN §9):
 *   bench_fit backdrops OUTDIR W H PROBE.exr...   held-out monitor images: each
 *       probe's central crop (aspect W:H) box-resampled to W x H and scaled to a
 *       mean of 0.4, plus "texture.exr" (a 3-px checker times seeded noise:
 *       the high-frequency backdrop)
 *   bench_fit alpha FIT/alpha.exr TRUTH/alpha.exr   IoU (silhouette vs true
 *       coverage > 0.05) and RMS alpha error over pixels where either is > 0
 *   bench_fit psnr RESULT.exr TRUTH.exr MASK.exr [CH]   PSNR (DESIGN §9) over
 *       MASK channel CH (default "S") > 0.5
 *   bench_fit lobes FIT_DIR   envmatte lobes outside em_lobe_valid's bounds
 *   bench_fit oracle FIT_DIR TRANSPORT.bin OUT_DIR   the one-Gaussian matte a
 *       fit could at best measure from sweeps: each object pixel's lobe from
 *       the moments of its true back-monitor transport (amplitude the RGB sum,
 *       centre and covariance of the grey weights less the pixel box), the
 *       other channels (F, D) and alpha.exr copied from FIT_DIR
 *   bench_fit truelobes FIT_DIR TRANSPORT.bin LINK [REF_FIT_DIR]   the true
 *       transport's lobes per silhouette pixel (back-monitor samples in LINK-px
 *       cells, 8-connected groups with >= 2 % of the light) against the fit's:
 *       the share of one-lobe pixels given 2 lobes, and of those the ones the
 *       reference fit (the noiseless captures') gives fewer: what the noise added
 * Output: one "key value" per line. Without arguments (as run-bench.sh runs
 * every bench_* binary) it only says so: the tables come from bench_fit.sh.
 */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/exrio.h"
#include "lib/rng.h"
#include "tests/sim/transport.h"
#include "workers/alpha.h"
#include "workers/composite.h"
#include "workers/em_run.h"
#include "workers/fitio.h"

static int fail(const char *what, int rc, const struct vt_err *e)
{
	fprintf(stderr, "bench_fit: %s: %s\n", what, vt_err_msg(e, rc));
	return 1;
}

static int backdrops(int argc, char **argv)
{
	struct vt_err err = { "" };
	const char *dir = argv[2];
	size_t W = (size_t)atol(argv[3]), H = (size_t)atol(argv[4]);
	char path[4096];
	struct vt_image out;
	int rc;
	for (int i = 5; i < argc; i++) {
		struct vt_image p;
		if ((rc = exrio_read_rgb(argv[i], &p, &err)))
			return fail(argv[i], rc, &err);
		/* central crop with the monitor's aspect, half the probe's width */
		double cw = p.width * 0.5, ch = cw * (double)H / (double)W;
		if (ch > p.height * 0.8)
			ch = p.height * 0.8, cw = ch * (double)W / (double)H;
		double x0 = (p.width - cw) / 2, y0 = (p.height - ch) / 2;
		img_alloc(&out, W, H, 3, NULL);
		double sum = 0;
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++) {
				double a0 = x0 + cw * x / W, a1 = x0 + cw * (x + 1) / W;
				double b0 = y0 + ch * y / H, b1 = y0 + ch * (y + 1) / H;
				double acc[3] = { 0 }, n = 0;
				for (size_t yy = (size_t)b0; yy < (size_t)ceil(b1) && yy < p.height; yy++)
					for (size_t xx = (size_t)a0; xx < (size_t)ceil(a1) && xx < p.width;
					     xx++) {
						const float *v = img_px(&p, xx, yy);
						for (int c = 0; c < 3; c++)
							acc[c] += isfinite(v[c]) && v[c] > 0 ? v[c] : 0;
						n++;
					}
				for (int c = 0; c < 3; c++) {
					img_px(&out, x, y)[c] = (float)(n ? acc[c] / n : 0);
					sum += n ? acc[c] / n : 0;
				}
			}
		double scale = sum > 0 ? 0.4 / (sum / (3.0 * W * H)) : 1;
		for (size_t k = 0; k < img_count(&out); k++)
			out.data[k] = (float)fmin(out.data[k] * scale, 4.0);
		const char *base = strrchr(argv[i], '/');
		snprintf(path, sizeof(path), "%s/%s", dir, base ? base + 1 : argv[i]);
		if ((rc = exrio_write_rgb(path, &out, NULL, &err)))
			return fail(path, rc, &err);
		img_free(&out);
		img_free(&p);
	}
	/* texture: random grey level per 4x4 check (sharp edges every 4 px);
	 * noise: an independent random level per pixel (the extreme case: it
	 * resolves the simulator's 16-ray sampling of each pixel's transport) */
	img_alloc(&out, W, H, 3, NULL);
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++)
			for (int c = 0; c < 3; c++)
				img_px(&out, x, y)[c] = (float)(0.5 + 0.3 * sin(0.013 * x + c) *
							       cos(0.021 * y) + 0.1 * sin(0.05 * (x + y)));
	snprintf(path, sizeof(path), "%s/smooth.exr", dir);
	if ((rc = exrio_write_rgb(path, &out, NULL, &err)))
		return fail(path, rc, &err);
	img_free(&out);
	for (int kind = 0; kind < 2; kind++) {
		struct rng r;
		rng_seed(&r, 2002 + (uint64_t)kind);
		img_alloc(&out, W, H, 3, NULL);
		size_t cell = kind ? 1 : 4, cw = (W + cell - 1) / cell;
		float *lv = malloc(cw * ((H + cell - 1) / cell) * 3 * sizeof(float));
		for (size_t i = 0; i < cw * ((H + cell - 1) / cell) * 3; i++)
			lv[i] = (float)(0.05 + 0.95 * rng_uniform(&r));
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++)
				for (int c = 0; c < 3; c++)
					img_px(&out, x, y)[c] = lv[((y / cell) * cw + x / cell) * 3 + c];
		free(lv);
		snprintf(path, sizeof(path), "%s/%s.exr", dir, kind ? "noise" : "texture");
		if ((rc = exrio_write_rgb(path, &out, NULL, &err)))
			return fail(path, rc, &err);
		img_free(&out);
	}
	return 0;
}

static int alpha_eval(char **argv)
{
	static const char *const A[1] = { "A" }, *const AS[2] = { "A", "S" };
	struct vt_image fit, truth;
	struct vt_err err = { "" };
	int rc;
	if ((rc = exrio_read(argv[2], AS, 2, &fit, &err)))
		return fail(argv[2], rc, &err);
	if ((rc = exrio_read(argv[3], A, 1, &truth, &err)))
		return fail(argv[3], rc, &err);
	double iou = alpha_iou(&fit, 1, &truth, 0, 0.05);
	double se = 0;
	size_t n = 0, np = truth.width * truth.height;
	for (size_t p = 0; p < np; p++) {
		double a = fit.data[2 * p], t = truth.data[p];
		if (a > 0 || t > 0) {
			se += (a - t) * (a - t);
			n++;
		}
	}
	printf("iou %.5f\nrms %.5f\npixels %zu\n", iou, n ? sqrt(se / n) : 0, n);
	return 0;
}

static int psnr(int argc, char **argv)
{
	struct vt_image a, t, m;
	struct vt_err err = { "" };
	const char *ch[1] = { argc > 5 ? argv[5] : "S" };
	int rc;
	if ((rc = exrio_read_rgb(argv[2], &a, &err)))
		return fail(argv[2], rc, &err);
	if ((rc = exrio_read_rgb(argv[3], &t, &err)))
		return fail(argv[3], rc, &err);
	if ((rc = exrio_read(argv[4], ch, 1, &m, &err)))
		return fail(argv[4], rc, &err);
	if (a.width != t.width || a.height != t.height || m.width != t.width)
		return fail("psnr", -VT_EFORMAT, NULL);
	printf("psnr %.2f\n", comp_psnr(&a, &t, &m));
	return 0;
}

/*
 * envmatte: the stored lobes of FIT/envmatte.exr against em_lobe_valid's
 * bounds; prints lobes, out-of-bounds lobes, the largest amplitude and the
 * widest lobe, and the first few offenders.
 */
static int lobes(const char *dir)
{
	struct vt_image em;
	struct fitio_em_meta meta;
	struct vt_err err = { "" };
	int rc;
	if ((rc = fitio_read_envmatte(dir, &em, &meta, &err)))
		return fail(dir, rc, &err);
	double W = meta.mon_w ? (double)meta.mon_w : 960, H = meta.mon_h ? (double)meta.mon_h : 540;
	size_t n = 0, bad = 0, shown = 0;
	double amax = 0, smax = 0;
	for (size_t y = 0; y < em.height; y++)
		for (size_t x = 0; x < em.width; x++) {
			struct em_fit f;
			em_unpack(img_px(&em, x, y), &f);
			for (int l = 0; l < f.count; l++) {
				const struct em_lobe *lo = &f.lobe[l];
				n++;
				amax = fmax(amax, fmax(lo->a[0], fmax(lo->a[1], lo->a[2])));
				smax = fmax(smax, lo->sigma_major);
				if (em_lobe_valid(lo, W, H))
					continue;
				bad++;
				if (shown++ < 5)
					fprintf(stderr, "bench_fit: (%zu, %zu) lobe %d: a %g %g %g at (%g, %g) sigma %g/%g\n",
						x, y, l, lo->a[0], lo->a[1], lo->a[2], lo->u, lo->v,
						lo->sigma_major, lo->sigma_minor);
			}
		}
	printf("lobes %zu\nout_of_bounds %zu\namp_max %.4g\nsigma_max %.4g\n", n, bad, amax, smax);
	img_free(&em);
	return 0;
}

/*
 * envmatte: the moments lobe of the true transport per object pixel (see the
 * file comment); what sweeps of any width measure of a lobe is at most its
 * centre and covariance, so this separates the fit's error from the model's.
 */
static int oracle(const char *fitdir, const char *tpath, const char *outdir)
{
	struct vt_image em = { 0 }, alpha = { 0 }, used = { 0 };
	struct fitio_em_meta meta;
	struct transport tr;
	struct vt_err err = { "" };
	char path[4096], cmd[8400];
	int rc;
	if ((rc = fitio_read_envmatte(fitdir, &em, &meta, &err)))
		return fail(fitdir, rc, &err);
	snprintf(path, sizeof(path), "%s/alpha.exr", fitdir);
	if ((rc = fitio_read_alpha(path, &alpha, &err)))
		return fail(path, rc, &err);
	if ((rc = tr_load(tpath, &tr, &err)))
		return fail(tpath, rc, &err);
	size_t W = em.width, H = em.height, mw = tr.mon_w[RIG_BACK];
	if (tr.width != W || tr.height != H || alpha.width != W || alpha.height != H)
		return fail("oracle: sizes differ", -VT_EFORMAT, NULL);
	if ((rc = img_alloc(&used, (W + 7) / 8, (H + 7) / 8, 1, &err)))
		return fail("oracle", rc, &err);
	double smax = EM_SIGMA_MAX_FRAC * fmax(tr.mon_w[RIG_BACK], tr.mon_h[RIG_BACK]);
	for (size_t p = 0; p < W * H; p++) {
		if (!(alpha.data[2 * p + 1] > 0.5f))
			continue;
		used.data[(p / W / 8) * used.width + (p % W) / 8] = 1;
		double a[3] = { 0 }, s0 = 0, su = 0, sv = 0, suu = 0, svv = 0, suv = 0;
		for (uint64_t k = tr.offset[p]; k < tr.offset[p + 1]; k++) {
			const struct tr_sample *t = &tr.sample[k];
			if ((t->target >> TR_KIND_SHIFT) != TR_BACK)
				continue;
			double u = (double)((t->target & TR_TEXEL_MASK) % mw) + 0.5;
			double v = (double)((t->target & TR_TEXEL_MASK) / mw) + 0.5;
			double g = (double)t->w[0] + t->w[1] + t->w[2];
			for (int c = 0; c < 3; c++)
				a[c] += t->w[c];
			s0 += g, su += g * u, sv += g * v, suu += g * u * u, svv += g * v * v;
			suv += g * u * v;
		}
		float *px = img_px(&em, p % W, p / W);
		float keep[7];
		memcpy(keep, px + 16, sizeof(keep));
		struct em_fit f = { 0 };
		if (s0 > 0) {
			double mu = su / s0, mv = sv / s0;
			double cuu = fmax(suu / s0 - mu * mu - EMS_BOX_VAR, 0);
			double cvv = fmax(svv / s0 - mv * mv - EMS_BOX_VAR, 0), cuv = suv / s0 - mu * mv;
			double tr2 = 0.5 * (cuu + cvv), df = 0.5 * (cuu - cvv);
			double rad = sqrt(df * df + cuv * cuv);
			struct em_lobe *l = &f.lobe[0];
			memcpy(l->a, a, sizeof(a));
			l->u = mu, l->v = mv;
			l->sigma_major = fmin(sqrt(fmax(tr2 + rad, 0)), smax);
			l->sigma_minor = sqrt(fmax(tr2 - rad, 0));
			l->sigma_major = fmax(l->sigma_major, EM_SIGMA_MIN * 1.01);
			l->sigma_minor = fmin(fmax(l->sigma_minor, EM_SIGMA_MIN * 1.01), l->sigma_major);
			l->theta = 0.5 * atan2(2 * cuv, cuu - cvv);
			f.count = 1;
		}
		em_pack(&f, px);
		memcpy(px + 16, keep, sizeof(keep));
		px[17] = (float)f.count;
	}
	if ((rc = fitio_write_envmatte(outdir, &em, &used, &meta, &err)))
		return fail(outdir, rc, &err);
	snprintf(cmd, sizeof(cmd), "cp '%s/alpha.exr' '%s/'", fitdir, outdir);
	rc = system(cmd);
	tr_free(&tr);
	img_free(&em);
	img_free(&alpha);
	img_free(&used);
	return rc ? 1 : 0;
}

/*
 * The lobes of the true transport per object pixel of FIT_DIR's silhouette:
 * its back-monitor samples binned in cells of LINK px, 8-connected groups of
 * occupied cells, those with >= 2 % of the pixel's back-monitor light (the
 * fit's min_amp_frac) counted: lobes apart by more than about LINK (the
 * plan's sweep sigma: what sweeps resolve). Prints how many object pixels
 * have 1 and 2+ true lobes, and of the one-lobe ones how many the fit gave
 * 2 lobes ("share": the issue-16 target, <= 2 %).
 */
static int truelobes(const char *fitdir, const char *tpath, double link, const char *refdir)
{
	struct vt_image em = { 0 }, alpha = { 0 }, ref = { 0 };
	struct fitio_em_meta meta;
	struct transport tr;
	struct vt_err err = { "" };
	char path[4096];
	int rc;
	if (!(link >= 1 && link < 1000))
		return fail("truelobes: LINK px in [1, 1000)", -VT_EUSAGE, NULL);
	if ((rc = fitio_read_envmatte(fitdir, &em, &meta, &err)))
		return fail(fitdir, rc, &err);
	snprintf(path, sizeof(path), "%s/alpha.exr", fitdir);
	if ((rc = fitio_read_alpha(path, &alpha, &err)))
		return fail(path, rc, &err);
	if (refdir && (rc = fitio_read_envmatte(refdir, &ref, &meta, &err)))
		return fail(refdir, rc, &err);
	if ((rc = tr_load(tpath, &tr, &err)))
		return fail(tpath, rc, &err);
	size_t W = em.width, H = em.height, mw = tr.mon_w[RIG_BACK], mh = tr.mon_h[RIG_BACK];
	if (tr.width != W || tr.height != H || alpha.width != W || alpha.height != H ||
	    (refdir && (ref.width != W || ref.height != H)))
		return fail("truelobes: sizes differ", -VT_EFORMAT, NULL);
	size_t gw = (size_t)(mw / link) + 2, gh = (size_t)(mh / link) + 2, ng = gw * gh;
	double *cell = calloc(ng, sizeof(double));
	size_t *stack = malloc(ng * sizeof(size_t)), *touched = malloc(ng * sizeof(size_t));
	unsigned char *seen = calloc(ng, 1);
	if (!cell || !stack || !touched || !seen)
		return fail("truelobes", -ENOMEM, NULL);
	size_t n1 = 0, n2 = 0, two_of_1 = 0, one_of_2 = 0, added = 0;
	for (size_t p = 0; p < W * H; p++) {
		if (!(alpha.data[2 * p + 1] > 0.5f))
			continue;
		size_t nt = 0;
		double G = 0;
		for (uint64_t k = tr.offset[p]; k < tr.offset[p + 1]; k++) {
			const struct tr_sample *t = &tr.sample[k];
			if ((t->target >> TR_KIND_SHIFT) != TR_BACK)
				continue;
			size_t tx = (t->target & TR_TEXEL_MASK) % mw, ty = (t->target & TR_TEXEL_MASK) / mw;
			size_t c = (size_t)((double)ty / link) * gw + (size_t)((double)tx / link);
			double g = (double)t->w[0] + t->w[1] + t->w[2];
			if (!(g > 0) || c >= ng)
				continue;
			if (cell[c] == 0)
				touched[nt++] = c;
			cell[c] += g;
			G += g;
		}
		int lobes = 0;
		for (size_t i = 0; i < nt; i++) {
			size_t c0 = touched[i];
			if (seen[c0])
				continue;
			double cw = 0;
			size_t sp = 0;
			stack[sp++] = c0;
			seen[c0] = 1;
			while (sp) {
				size_t c = stack[--sp], cx = c % gw, cy = c / gw;
				cw += cell[c];
				for (int dy = -1; dy <= 1; dy++)
					for (int dx = -1; dx <= 1; dx++) {
						long x = (long)cx + dx, y = (long)cy + dy;
						if (x < 0 || y < 0 || x >= (long)gw || y >= (long)gh)
							continue;
						size_t q = (size_t)y * gw + (size_t)x;
						if (cell[q] > 0 && !seen[q])
							seen[q] = 1, stack[sp++] = q;
					}
			}
			lobes += cw >= 0.02 * G;
		}
		for (size_t i = 0; i < nt; i++)
			cell[touched[i]] = 0, seen[touched[i]] = 0;
		if (!lobes)
			continue;
		struct em_fit f;
		em_unpack(img_px(&em, p % W, p / W), &f);
		if (lobes == 1) {
			n1++;
			two_of_1 += f.count == 2;
			if (refdir && f.count == 2) { /* 2 lobes here, fewer in the reference fit */
				struct em_fit g;
				em_unpack(img_px(&ref, p % W, p / W), &g);
				added += g.count < 2;
			}
		} else {
			n2++;
			one_of_2 += f.count == 1;
		}
	}
	printf("truth1 %zu\ntruth2 %zu\ntwo_of_truth1 %zu\none_of_truth2 %zu\nshare %.4f\n", n1, n2,
	       two_of_1, one_of_2, n1 ? (double)two_of_1 / (double)n1 : 0.0);
	if (refdir)
		printf("added_vs_ref %zu\nshare_added %.4f\n", added, n1 ? (double)added / (double)n1 : 0.0);
	free(cell);
	free(stack);
	free(touched);
	free(seen);
	tr_free(&tr);
	img_free(&em);
	img_free(&alpha);
	img_free(&ref);
	return 0;
}

int main(int argc, char **argv)
{
	if (argc >= 5 && !strcmp(argv[1], "backdrops"))
		return backdrops(argc, argv);
	if (argc == 4 && !strcmp(argv[1], "alpha"))
		return alpha_eval(argv);
	if (argc >= 5 && !strcmp(argv[1], "psnr"))
		return psnr(argc, argv);
	if (argc == 3 && !strcmp(argv[1], "lobes")) /* envmatte: lobes outside the bounds */
		return lobes(argv[2]);
	if ((argc == 5 || argc == 6) && !strcmp(argv[1], "truelobes"))
		return truelobes(argv[2], argv[3], atof(argv[4]), argc == 6 ? argv[5] : NULL);
	if (argc == 5 && !strcmp(argv[1], "oracle"))
		return oracle(argv[2], argv[3], argv[4]);
	if (argc >= 3 && !strcmp(argv[1], "finite")) { /* every channel of every file finite */
		for (int i = 2; i < argc; i++) {
			struct vt_image im;
			struct vt_err err = { "" };
			int rc = exrio_read(argv[i], NULL, 0, &im, &err);
			if (rc)
				return fail(argv[i], rc, &err);
			size_t bad = 0;
			for (size_t k = 0; k < img_count(&im); k++)
				bad += !isfinite(im.data[k]);
			printf("%s nonfinite %zu of %zu\n", argv[i], bad, img_count(&im));
			img_free(&im);
			if (bad)
				return 1;
		}
		return 0;
	}
	if (argc == 1 || (argc == 2 && !strcmp(argv[1], "--quick"))) {
		/* run by tests/bench/run-bench.sh: the table comes from bench_fit.sh */
		printf("bench_fit: helper of tests/bench/bench_fit.sh (which prints the fitting tables)\n");
		return 0;
	}
	fprintf(stderr, "usage: bench_fit backdrops DIR W H PROBE...|alpha FIT TRUTH|psnr R T M [CH]\n");
	return 2;
}
