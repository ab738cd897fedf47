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
 *   bench_fit gausslobes FIT_DIR TRANSPORT.bin CS_DIR TAU [REF_FIT_DIR]   the
 *       same share with "the truth has one lobe" judged by what the sweeps
 *       see: a silhouette pixel's true back-monitor transport is one lobe
 *       when the single Gaussian of its moments (weights' mean and
 *       covariance over the texel centres) predicts its true response to
 *       every back sweep of CS_DIR to within TAU of the responses' sum of
 *       squares, sum (R - R_G)^2 <= TAU sum R^2 (R = sum_k g_k P_j(c_k), R_G =
 *       W sigma / sqrt(sigma^2 + d'Sd) exp(-(d'mu - s)^2 / 2(sigma^2 + d'Sd)));
 *       BENCH_GL_LIST=1 also lists those of them given 2 lobes ("px X Y ...":
 *       the mirror ball's lie along the monitor's edges)
 *   bench_fit zscore NOISY_SET CLEAN_SET ALPHA.exr PREFIX...   the merge's
 *       variance against the noise it reports, as the fits read it (captures
 *       less the black frame): z = (noisy - clean) / sqrt(var) over the
 *       silhouette, per file prefix and in brightness bands
 *   bench_fit pcaoracle NOISY_SET CLEAN_SET ALPHA.exr   PCA's mean k on the
 *       noisy light images with no floor, with the merge's variance and with
 *       the noise measured against the clean set, and on the clean images
 *   bench_fit cpu CMD ARG...   runs CMD (output discarded) and prints its CPU
 *       seconds (user + sys, from wait4's rusage: microseconds, where
 *       /usr/bin/time prints hundredths, too coarse for a 0.1 s stage)
 *   bench_fit strip IN_SET OUT_SET   the capture set as the spool wrote it
 *       before issue 16: every merged capture rewritten with R, G, B and
 *       flags only (ZIP, its own tile size), the variance dropped; other
 *       files copied byte for byte
 *   bench_fit radiance TRUTH.exr REF.exr [OTHER.exr...]   merged captures
 *       against the true radiance of the same step: per capture "rad I rel2
 *       n d2 t2" (sums of the squared relative error, samples, squared error,
 *       squared truth) over the channels whose truth is >= 1 % of the frame's
 *       brightest and >= 1e-3 (tests/bench/bench_hdr's mask) at pixels REF
 *       (the full bracket) does not flag saturated: beyond every bracket
 * Output: one "key value" per line. Without arguments (as run-bench.sh runs
 * every bench_* binary) it only says so: the tables come from bench_fit.sh.
 */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <dirent.h>
#include <fcntl.h>
#include <limits.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include "daemon/spool.h"
#include "lib/exrio.h"
#include "lib/rng.h"
#include "tests/sim/transport.h"
#include "workers/alpha.h"
#include "workers/composite.h"
#include "workers/em_run.h"
#include "workers/fitio.h"
#include "workers/hdr.h"
#include "workers/pca.h"
#include "workers/pca_model.h"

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
/* A fit's envmatte and alpha, the reference fit's envmatte (refdir may be NULL) and the
 * true transport, all of one size; 1 (said) otherwise. */
static int lobe_inputs(const char *fitdir, const char *tpath, const char *refdir,
		       struct vt_image *em, struct vt_image *alpha, struct vt_image *ref,
		       struct transport *tr)
{
	struct fitio_em_meta meta;
	struct vt_err err = { "" };
	char path[4096];
	int rc;
	if ((rc = fitio_read_envmatte(fitdir, em, &meta, &err)))
		return fail(fitdir, rc, &err);
	snprintf(path, sizeof(path), "%s/alpha.exr", fitdir);
	if ((rc = fitio_read_alpha(path, alpha, &err)))
		return fail(path, rc, &err);
	if (refdir && (rc = fitio_read_envmatte(refdir, ref, &meta, &err)))
		return fail(refdir, rc, &err);
	if ((rc = tr_load(tpath, tr, &err)))
		return fail(tpath, rc, &err);
	if (tr->width != em->width || tr->height != em->height || alpha->width != em->width ||
	    alpha->height != em->height ||
	    (refdir && (ref->width != em->width || ref->height != em->height)))
		return fail("lobes: the fit, the reference fit and the transport differ in size",
			    -VT_EFORMAT, NULL);
	return 0;
}

static int truelobes(const char *fitdir, const char *tpath, double link, const char *refdir)
{
	struct vt_image em = { 0 }, alpha = { 0 }, ref = { 0 };
	struct transport tr;
	if (!(link >= 1 && link < 1000))
		return fail("truelobes: LINK px in [1, 1000)", -VT_EUSAGE, NULL);
	if (lobe_inputs(fitdir, tpath, refdir, &em, &alpha, &ref, &tr))
		return 1;
	size_t W = em.width, H = em.height, mw = tr.mon_w[RIG_BACK], mh = tr.mon_h[RIG_BACK];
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

/* A transport sample's grey weight and texel centre on the back monitor (mw texels
 * wide); false if it lands elsewhere or carries nothing. */
static bool back_texel(const struct tr_sample *t, size_t mw, double *g, double *x, double *y)
{
	*g = (double)t->w[0] + t->w[1] + t->w[2];
	if ((t->target >> TR_KIND_SHIFT) != TR_BACK || !(*g > 0))
		return false;
	*x = (double)((t->target & TR_TEXEL_MASK) % mw) + 0.5;
	*y = (double)((t->target & TR_TEXEL_MASK) / mw) + 0.5;
	return true;
}

/* bench_fit gausslobes (see the top) */
static int gausslobes(const char *fitdir, const char *tpath, const char *csdir, double tau,
		      const char *refdir)
{
	struct vt_image em = { 0 }, alpha = { 0 }, ref = { 0 };
	struct capture_set cs;
	struct transport tr;
	struct vt_err err = { "" };
	size_t *idx = NULL;
	int rc;
	if (!(tau > 0 && tau < 1))
		return fail("gausslobes: TAU in (0, 1)", -VT_EUSAGE, NULL);
	if ((rc = cs_load(csdir, &cs, &err)))
		return fail(csdir, rc, &err);
	if (lobe_inputs(fitdir, tpath, refdir, &em, &alpha, &ref, &tr))
		return 1;
	size_t W = em.width, H = em.height, mw = tr.mon_w[RIG_BACK];
	size_t ns = cs_select(&cs, CS_SWEEP, &idx), nb = 0;
	for (size_t j = 0; j < ns; j++)
		if (cs.image[idx[j]].monitor == RIG_BACK)
			idx[nb++] = idx[j];
	if (!nb)
		return fail("gausslobes: no back-monitor sweeps", -VT_EMISSING, NULL);
	size_t n1 = 0, nother = 0, two_of_1 = 0, added = 0;
	for (size_t p = 0; p < W * H; p++) {
		if (!(alpha.data[2 * p + 1] > 0.5f))
			continue;
		double G = 0, mx = 0, my = 0, sxx = 0, sxy = 0, syy = 0;
		for (int pass = 0; pass < 2; pass++) {
			if (pass && G > 0) /* the mean, then the covariance about it */
				mx /= G, my /= G;
			for (uint64_t k = tr.offset[p]; k < tr.offset[p + 1]; k++) {
				double g, x, y;
				if (!back_texel(&tr.sample[k], mw, &g, &x, &y))
					continue;
				if (!pass) {
					G += g, mx += g * x, my += g * y;
				} else {
					double dx = x - mx, dy = y - my;
					sxx += g * dx * dx, sxy += g * dx * dy, syy += g * dy * dy;
				}
			}
		}
		if (!(G > 0))
			continue;
		sxx /= G, sxy /= G, syy /= G;
		double r2 = 0, e2 = 0;
		for (size_t j = 0; j < nb; j++) {
			const struct pattern *pt = &cs.image[idx[j]].pat;
			double d0 = pt->dir[0], d1 = pt->dir[1], sg2 = pt->sigma_px * pt->sigma_px, R = 0;
			for (uint64_t k = tr.offset[p]; k < tr.offset[p + 1]; k++) {
				double g, x, y;
				if (!back_texel(&tr.sample[k], mw, &g, &x, &y))
					continue;
				double u = x * d0 + y * d1 - pt->offset_px;
				R += g * exp(-u * u / (2 * sg2));
			}
			double v = d0 * d0 * sxx + 2 * d0 * d1 * sxy + d1 * d1 * syy,
			       u = mx * d0 + my * d1 - pt->offset_px;
			double RG = G * sqrt(sg2 / (sg2 + v)) * exp(-u * u / (2 * (sg2 + v)));
			r2 += R * R;
			e2 += (R - RG) * (R - RG);
		}
		if (!(r2 > 0))
			continue;
		struct em_fit f;
		em_unpack(img_px(&em, p % W, p / W), &f);
		if (e2 <= tau * r2) {
			n1++;
			two_of_1 += f.count == 2;
			if (f.count == 2 && getenv("BENCH_GL_LIST")) /* the pixels themselves */
				printf("px %zu %zu e2/r2 %.2e lobes (%.0f %.0f s %.1f %.1f A %.3g) (%.0f %.0f s %.1f %.1f A %.3g) residual %.3g\n",
				       p % W, p / W, e2 / r2, f.lobe[0].u, f.lobe[0].v, f.lobe[0].sigma_major,
				       f.lobe[0].sigma_minor, f.lobe[0].a[0] + f.lobe[0].a[1] + f.lobe[0].a[2],
				       f.lobe[1].u, f.lobe[1].v, f.lobe[1].sigma_major, f.lobe[1].sigma_minor,
				       f.lobe[1].a[0] + f.lobe[1].a[1] + f.lobe[1].a[2], f.residual);
			if (refdir && f.count == 2) {
				struct em_fit g;
				em_unpack(img_px(&ref, p % W, p / W), &g);
				added += g.count < 2;
			}
		} else {
			nother++;
		}
	}
	printf("gauss1 %zu\nnot_gauss1 %zu\ntwo_of_gauss1 %zu\nshare %.4f\n", n1, nother, two_of_1,
	       n1 ? (double)two_of_1 / (double)n1 : 0.0);
	if (refdir)
		printf("added_vs_ref %zu\nshare_added %.4f\n", added, n1 ? (double)added / (double)n1 : 0.0);
	free(idx);
	tr_free(&tr);
	img_free(&em);
	img_free(&alpha);
	img_free(&ref);
	return 0;
}

/*
 * bench_fit zscore NOISY_SET CLEAN_SET ALPHA.exr PREFIX...   is the merge's
 * variance honest where the fits read it? Over the silhouette pixels (S >
 * 0.5) of each capture FILE of NOISY_SET whose name starts with a PREFIX
 * ("light", "sweep", "black"), less black.exr of the same set (as the fits
 * subtract it, its variance added), z = (noisy - clean) / sqrt(var), clean
 * the same capture of CLEAN_SET (noise-free radiance of the same transport):
 * per prefix "z PREFIX n mean var" and the same in three brightness
 * bands of the clean response against the set's brightest ("zt PREFIX
 * BAND n var": < 1 %, 1-10 %, > 10 %); "black" is the black frame alone.
 */
static int read_var_capture(const char *dir, const char *file, struct vt_image *rad,
			    struct vt_image *var, bool want_var)
{
	static const char *const rgb[3] = { "R", "G", "B" },
				 *const vn[3] = { "variance.R", "variance.G", "variance.B" };
	char p[PATH_MAX];
	struct vt_err err = { "" };
	snprintf(p, sizeof(p), "%s/%s", dir, file);
	int rc = exrio_read(p, rgb, 3, rad, &err);
	if (!rc && want_var)
		rc = exrio_read(p, vn, 3, var, &err);
	if (rc)
		fail(p, rc, &err);
	return rc;
}

static int zscore(int argc, char **argv)
{
	const char *nd = argv[2], *cd = argv[3];
	struct vt_image alpha = { 0 }, nb = { 0 }, nbv = { 0 }, cb = { 0 }, dummy = { 0 };
	struct vt_err err = { "" };
	int rc;
	if ((rc = fitio_read_alpha(argv[4], &alpha, &err)))
		return fail(argv[4], rc, &err);
	if (read_var_capture(nd, "black.exr", &nb, &nbv, true) ||
	    read_var_capture(cd, "black.exr", &cb, &dummy, false))
		return 1;
	size_t W = nb.width, H = nb.height;
	for (int a = 5; a < argc; a++) {
		const char *pre = argv[a];
		DIR *d = opendir(nd);
		struct dirent *e;
		double s1 = 0, s2 = 0, cnt = 0, ts2[3] = { 0 }, tn[3] = { 0 };
		double cmax = 0;
		/* brightness terciles: from the clean response's peak over the set, two passes */
		for (int pass = 0; pass < 2; pass++) {
			rewinddir(d);
			while ((e = readdir(d))) {
				if (strncmp(e->d_name, pre, strlen(pre)) || strstr(e->d_name, "-ref"))
					continue;
				struct vt_image n = { 0 }, v = { 0 }, c = { 0 };
				bool isblack = !strcmp(pre, "black");
				if (read_var_capture(nd, e->d_name, &n, &v, true) ||
				    read_var_capture(cd, e->d_name, &c, &dummy, false))
					return 1;
				for (size_t p = 0; p < W * H; p++) {
					if (!(alpha.data[2 * p + 1] > 0.5f))
						continue;
					for (int ch = 0; ch < 3; ch++) {
						size_t i = 3 * p + ch;
						double yn = n.data[i], yc = c.data[i], vv = v.data[i];
						if (!isblack) {
							yn -= nb.data[i], yc -= cb.data[i], vv += nbv.data[i];
						}
						if (!(vv > 0) || !isfinite(yn))
							continue;
						if (!pass) {
							cmax = fmax(cmax, yc);
							continue;
						}
						double z = (yn - yc) / sqrt(vv);
						s1 += z, s2 += z * z, cnt++;
						int t = yc < cmax / 100 ? 0 : yc < cmax / 10 ? 1 : 2;
						ts2[t] += z * z, tn[t]++;
					}
				}
				img_free(&n);
				img_free(&v);
				img_free(&c);
			}
		}
		closedir(d);
		double m = cnt ? s1 / cnt : 0;
		printf("z %s n %.0f mean %.4f var %.4f\n", pre, cnt, m, cnt ? s2 / cnt - m * m : 0);
		for (int t = 0; t < 3; t++)
			printf("zt %s %s n %.0f var %.4f\n", pre, t == 0 ? "<1%" : t == 1 ? "1-10%" : ">10%",
			       tn[t], tn[t] ? ts2[t] / tn[t] : 0);
	}
	img_free(&alpha);
	img_free(&nb);
	img_free(&nbv);
	img_free(&cb);
	img_free(&dummy);
	return 0;
}

/*
 * bench_fit pcaoracle NOISY_SET CLEAN_SET ALPHA.exr   PCA's rank against
 * the noise it is told: the noisy set's light images (less nothing: as
 * pca_run reads them) fitted over the silhouette blocks with no floor, with
 * the merge's variance (the mean over the images of the "variance"
 * channels, as pca_run), and with the noise measured against the clean set
 * (per pixel and channel the mean over the images of (noisy - clean)^2);
 * the clean set's light images with no floor; "k NAME mean_k" each, and
 * "floor NAME rms".
 */
static int pcaoracle(char **argv)
{
	struct capture_set cs;
	struct vt_err err = { "" };
	struct vt_image alpha = { 0 }, mask = { 0 }, dummy = { 0 };
	size_t *idx = NULL;
	int rc;
	if ((rc = cs_load(argv[2], &cs, &err)))
		return fail(argv[2], rc, &err);
	if ((rc = fitio_read_alpha(argv[4], &alpha, &err)))
		return fail(argv[4], rc, &err);
	size_t n = cs_select(&cs, CS_LIGHT, &idx);
	if (!n)
		return fail("pcaoracle: no light images", -VT_EMISSING, NULL);
	struct vt_image *noisy = calloc(n, sizeof(*noisy)), *clean = calloc(n, sizeof(*clean));
	struct vt_image vm = { 0 }, ve = { 0 };
	int *light = calloc(n, sizeof(int));
	double *rot = calloc(n, sizeof(double));
	if (!noisy || !clean || !light || !rot)
		return fail("pcaoracle", -ENOMEM, NULL);
	size_t W = alpha.width, H = alpha.height;
	img_alloc(&mask, W, H, 1, NULL);
	for (size_t p = 0; p < W * H; p++)
		mask.data[p] = alpha.data[2 * p + 1] > 0.5f;
	img_alloc(&vm, W, H, 3, NULL);
	img_alloc(&ve, W, H, 3, NULL);
	for (size_t j = 0; j < n; j++) {
		const struct cs_image *im = &cs.image[idx[j]];
		struct vt_image v = { 0 };
		light[j] = im->light;
		rot[j] = im->rotation_deg;
		static const char *const fl[1] = { "flags" };
		struct vt_image f = { 0 };
		char fp[PATH_MAX];
		snprintf(fp, sizeof(fp), "%s/%s", argv[2], im->file);
		if (read_var_capture(argv[2], im->file, &noisy[j], &v, true) ||
		    read_var_capture(argv[3], im->file, &clean[j], &dummy, false) ||
		    exrio_read(fp, fl, 1, &f, &err))
			return 1;
		for (size_t i = 0; i < W * H * 3; i++) {
			if ((int)f.data[i / 3] & HDR_SATURATED) /* as pca_run: a bound, not noise */
				continue;
			double d = noisy[j].data[i] - clean[j].data[i];
			vm.data[i] += v.data[i] / (float)n;
			ve.data[i] += (float)(d * d / (double)n);
		}
		img_free(&v);
		img_free(&f);
	}
	for (int run = 0; run < 4; run++) {
		static const char *const name[4] = { "noisy_nofloor", "noisy_merge_var", "noisy_measured_var",
						      "clean" };
		struct pca_opts o;
		struct pca_model m;
		pca_opts_default(&o);
		o.noise_var = run == 1 ? &vm : run == 2 ? &ve : NULL;
		if ((rc = pca_fit(run == 3 ? clean : noisy, n, light, rot, &mask, &o, &m, &err)))
			return fail("pcaoracle: pca_fit", rc, &err);
		printf("k %s %.3f\nfloor %s %.4g\nbound %s %.4g\n", name[run], pca_mean_k(&m), name[run],
		       m.noise_rms, name[run], m.rms_bound);
		pca_free(&m);
	}
	for (size_t j = 0; j < n; j++)
		img_free(&noisy[j]), img_free(&clean[j]);
	free(noisy), free(clean), free(light), free(rot), free(idx);
	img_free(&vm), img_free(&ve), img_free(&mask), img_free(&alpha);
	cs_free(&cs);
	return 0;
}

static int copy_file(const char *from, const char *to)
{
	FILE *a = fopen(from, "rb"), *b = a ? fopen(to, "wb") : NULL;
	char buf[65536];
	size_t n;
	int rc = a && b ? 0 : 1;
	while (!rc && (n = fread(buf, 1, sizeof(buf), a)) > 0)
		rc = fwrite(buf, 1, n, b) != n;
	if (a)
		fclose(a);
	if (b && fclose(b))
		rc = 1;
	return rc;
}

/* bench_fit strip IN OUT: the pre-variance spool form of a capture set (see the top) */
static int strip(const char *in, const char *out)
{
	static const char *const names[4] = { "R", "G", "B", "flags" };
	DIR *d = opendir(in);
	struct dirent *e;
	int rc = 0;
	if (!d)
		return fail(in, -errno, NULL);
	while (!rc && (e = readdir(d))) {
		char a[PATH_MAX], b[PATH_MAX];
		size_t len = strlen(e->d_name);
		if (e->d_name[0] == '.')
			continue;
		snprintf(a, sizeof(a), "%s/%s", in, e->d_name);
		snprintf(b, sizeof(b), "%s/%s", out, e->d_name);
		struct exrio_info info;
		struct vt_err err = { "" };
		bool var = false;
		if (len > 4 && !strcmp(e->d_name + len - 4, ".exr") && !exrio_info(a, &info, &err))
			for (size_t i = 0; i < info.n_channels; i++)
				var |= !strcmp(info.channel[i], "variance.R");
		if (!var) {
			if (copy_file(a, b))
				rc = fail(a, -EIO, NULL);
			continue;
		}
		struct vt_image four = { 0 }, rad = { 0 }, flags = { 0 };
		if ((rc = exrio_read(a, names, 4, &four, &err)) ||
		    (rc = img_alloc(&rad, four.width, four.height, 3, &err)) ||
		    (rc = img_alloc(&flags, four.width, four.height, 1, &err))) {
			rc = fail(a, rc, &err);
		} else {
			for (size_t p = 0; p < four.width * four.height; p++) {
				memcpy(rad.data + 3 * p, four.data + 4 * p, 3 * sizeof(float));
				flags.data[p] = four.data[4 * p + 3];
			}
			if (spool_write_capture(b, &rad, NULL, &flags, info.tiled ? info.tile_w : 64,
						NULL, &err))
				rc = fail(b, -EIO, &err);
		}
		img_free(&four);
		img_free(&rad);
		img_free(&flags);
	}
	closedir(d);
	return rc;
}

/* bench_fit radiance TRUTH REF [OTHER...] (see the top) */
static int radiance(int argc, char **argv)
{
	static const char *const rgb[3] = { "R", "G", "B" }, *const fl[1] = { "flags" };
	struct vt_image t = { 0 }, f = { 0 };
	struct vt_err err = { "" };
	int rc;
	if ((rc = exrio_read(argv[2], rgb, 3, &t, &err)))
		return fail(argv[2], rc, &err);
	if ((rc = exrio_read(argv[3], fl, 1, &f, &err)) || f.width != t.width || f.height != t.height) {
		img_free(&t);
		return fail(argv[3], rc ? rc : -VT_EFORMAT, &err);
	}
	double peak = 0;
	for (size_t i = 0; i < img_count(&t); i++)
		peak = fmax(peak, t.data[i]);
	for (int a = 3; a < argc && !rc; a++) {
		struct vt_image l = { 0 };
		if ((rc = exrio_read(argv[a], rgb, 3, &l, &err)) || l.width != t.width ||
		    l.height != t.height) {
			rc = fail(argv[a], rc ? rc : -VT_EFORMAT, &err);
			img_free(&l);
			break;
		}
		double rel2 = 0, n = 0, d2 = 0, t2 = 0;
		for (size_t p = 0; p < t.width * t.height; p++) {
			if ((int)f.data[p] & 1) /* HDR_SATURATED in the full bracket */
				continue;
			for (int c = 0; c < 3; c++) {
				double tv = t.data[3 * p + c], lv = l.data[3 * p + c];
				if (!(tv >= 0.01 * peak) || !(tv >= 1e-3))
					continue;
				rel2 += (lv - tv) * (lv - tv) / (tv * tv);
				n++;
				d2 += (lv - tv) * (lv - tv);
				t2 += tv * tv;
			}
		}
		printf("rad %d %.9g %.0f %.9g %.9g\n", a - 3, rel2, n, d2, t2);
		img_free(&l);
	}
	img_free(&t);
	img_free(&f);
	return rc;
}

/* bench_fit cpu CMD...: the child's user + sys CPU seconds, exit status passed on */
static int cpu_of(char **cmd)
{
	pid_t pid = fork();
	if (pid < 0)
		return fail("fork", -errno, NULL);
	if (pid == 0) {
		int fd = open("/dev/null", O_WRONLY);
		if (fd >= 0) {
			dup2(fd, 1);
			dup2(fd, 2);
		}
		execvp(cmd[0], cmd);
		_exit(127);
	}
	int st = 0;
	struct rusage ru;
	if (wait4(pid, &st, 0, &ru) != pid)
		return fail("wait4", -errno, NULL);
	printf("cpu %.6f\n", (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec +
				     (double)ru.ru_stime.tv_sec + 1e-6 * (double)ru.ru_stime.tv_usec);
	return WIFEXITED(st) ? WEXITSTATUS(st) : 1;
}

int main(int argc, char **argv)
{
	if ((argc == 6 || argc == 7) && !strcmp(argv[1], "gausslobes"))
		return gausslobes(argv[2], argv[3], argv[4], atof(argv[5]), argc == 7 ? argv[6] : NULL);
	if (argc == 5 && !strcmp(argv[1], "pcaoracle"))
		return pcaoracle(argv);
	if (argc >= 6 && !strcmp(argv[1], "zscore"))
		return zscore(argc, argv);
	if (argc >= 4 && !strcmp(argv[1], "radiance"))
		return radiance(argc, argv);
	if (argc == 4 && !strcmp(argv[1], "strip"))
		return strip(argv[2], argv[3]);
	if (argc >= 3 && !strcmp(argv[1], "cpu"))
		return cpu_of(argv + 2);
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
