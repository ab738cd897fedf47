/*
 * scanfit — each fitting stage as a standalone command (DESIGN §2), the same
 * code the scannerd worker pool runs, on any capture set in the DESIGN §3 format:
 *
 *   scanfit alpha     CAPTURE_SET_DIR --out DIR [--alpha-t A] [--n-e N]
 *   scanfit envmatte  CAPTURE_SET_DIR --out DIR [--alpha FILE] [--max-iter N]
 *                     [--lobes 1|2] [--sweep-step K] [--directions MASK]
 *                     [--no-active-set] [--split-direct] [--threads N]
 *   scanfit pca       CAPTURE_SET_DIR --out DIR [--rms R] [--global] [--mask FILE]
 *   scanfit all       CAPTURE_SET_DIR --out DIR        (alpha, envmatte, pca)
 *   scanfit composite FIT_DIR --backdrop IMAGE --out FILE
 *
 * envmatte uses DIR/alpha.exr (or --alpha) for its object pixels when present;
 * pca uses the silhouette likewise for its blocks. One summary line per stage
 * on stdout; errors on stderr as "scanfit: what failed: where"; exit status 0,
 * 1 (failure) or 2 (usage).
 */
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

#include "lib/atomic_file.h"
#include "lib/capture_set.h"
#include "lib/exrio.h"
#include "lib/log.h"
#include "lib/pattern.h"
#include "lib/pngio.h"
#include "workers/alpha.h"
#include "workers/composite.h"
#include "workers/envmatte.h"
#include "workers/fitio.h"
#include "workers/pca.h"

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int usage(const char *why)
{
	if (why)
		fprintf(stderr, "scanfit: %s\n", why);
	fprintf(stderr,
		"usage: scanfit alpha|envmatte|pca|all CAPTURE_SET_DIR --out DIR [options]\n"
		"       scanfit composite FIT_DIR --backdrop IMAGE --out FILE\n"
		"alpha:    --alpha-t A (0.05)  --n-e N (50)\n"
		"envmatte: --alpha FILE  --max-iter N (10)  --lobes 1|2 (2)  --sweep-step K (1)\n"
		"          --directions MASK (all; bit g = direction group g)  --no-active-set\n"
		"          --split-direct  --threads N\n"
		"pca:      --rms R (0.01 of the mean radiance)  --global  --mask FILE\n");
	return 2;
}

struct args {
	const char *stage, *in, *out, *alpha, *mask, *backdrop;
	struct alpha_opts ao;
	struct em_opts eo;
	struct pca_opts po;
};

static int parse_num(const char *s, double lo, double hi, double *v)
{
	char *end;
	errno = 0;
	*v = strtod(s, &end);
	return (errno || *end || !(*v >= lo && *v <= hi)) ? -1 : 0;
}

static int parse(int argc, char **argv, struct args *a)
{
	double v;
	memset(a, 0, sizeof(*a));
	alpha_opts_default(&a->ao);
	em_opts_default(&a->eo);
	pca_opts_default(&a->po);
	if (argc < 3)
		return -1;
	a->stage = argv[1];
	a->in = argv[2];
	for (int i = 3; i < argc; i++) {
		const char *k = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
#define NEED()                                                                               \
	do {                                                                                 \
		if (!val)                                                                    \
			return -1;                                                           \
		i++;                                                                         \
	} while (0)
		if (!strcmp(k, "--out")) {
			NEED();
			a->out = val;
		} else if (!strcmp(k, "--alpha")) {
			NEED();
			a->alpha = val;
		} else if (!strcmp(k, "--mask")) {
			NEED();
			a->mask = val;
		} else if (!strcmp(k, "--backdrop")) {
			NEED();
			a->backdrop = val;
		} else if (!strcmp(k, "--alpha-t")) {
			NEED();
			if (parse_num(val, 0, 1, &a->ao.alpha_t))
				return -1;
		} else if (!strcmp(k, "--n-e")) {
			NEED();
			if (parse_num(val, 0, 1e9, &v))
				return -1;
			a->ao.n_e = (size_t)v;
		} else if (!strcmp(k, "--max-iter")) {
			NEED();
			if (parse_num(val, 1, 1000, &v))
				return -1;
			a->eo.max_iter = (int)v;
		} else if (!strcmp(k, "--lobes")) {
			NEED();
			if (parse_num(val, 1, 2, &v))
				return -1;
			a->eo.max_lobes = (int)v;
		} else if (!strcmp(k, "--sweep-step")) {
			NEED();
			if (parse_num(val, 1, 1000, &v))
				return -1;
			a->eo.sweep_step = (size_t)v;
		} else if (!strcmp(k, "--directions")) {
			NEED();
			if (parse_num(val, 1, 65535, &v))
				return -1;
			a->eo.dir_mask = (unsigned)v;
		} else if (!strcmp(k, "--no-active-set")) {
			a->eo.active_set = false;
		} else if (!strcmp(k, "--split-direct")) {
			a->eo.split_direct = true;
		} else if (!strcmp(k, "--threads")) {
			NEED();
			if (parse_num(val, 1, 64, &v))
				return -1;
			a->eo.threads = a->po.threads = (int)v;
		} else if (!strcmp(k, "--rms")) {
			NEED();
			if (parse_num(val, 1e-9, 1, &a->po.rms_rel))
				return -1;
		} else if (!strcmp(k, "--global")) {
			a->po.global_budget = true;
		} else {
			fprintf(stderr, "scanfit: unknown option %s\n", k);
			return -1;
		}
	}
	return a->out ? 0 : -1;
}

static int run_alpha(const struct capture_set *cs, struct args *a, struct vt_err *err)
{
	struct alpha_result res;
	double t0 = now_s();
	int rc = alpha_run(cs, &a->ao, &res, err);
	if (rc)
		return rc;
	double t1 = now_s();
	rc = fitio_write_alpha(a->out, &res, err);
	if (!rc)
		printf("alpha: %zu object pixels (%zu filled as holes) of %zux%zu in %.3f s\n",
		       res.n_object, res.n_filled, cs->width, cs->height, t1 - t0);
	alpha_result_free(&res);
	return rc;
}

/* The silhouette to use: --alpha/--mask FILE, else OUT/alpha.exr if it exists. */
static int load_alpha(const char *file, const char *out, struct vt_image *alpha, bool *have,
		      struct vt_err *err)
{
	char path[PATH_MAX];
	*have = false;
	if (!file) {
		snprintf(path, sizeof(path), "%s/alpha.exr", out);
		if (access(path, R_OK))
			return 0;
		file = path;
	}
	int rc = fitio_read_alpha(file, alpha, err);
	if (!rc)
		*have = true;
	return rc;
}

static int run_envmatte(const struct capture_set *cs, struct args *a, struct vt_err *err)
{
	struct vt_image alpha = { 0 }, em = { 0 }, blocks = { 0 };
	struct fitio_em_meta meta = { 0 };
	bool have;
	int rc = load_alpha(a->alpha, a->out, &alpha, &have, err);
	if (rc)
		return rc;
	double t0 = now_s();
	rc = em_run(cs, have ? &alpha : NULL, &a->eo, &em, &blocks, &meta.stats, err);
	if (rc)
		goto out;
	meta.seconds = now_s() - t0;
	meta.mon_w = cs->monitor[0].width_px;
	meta.mon_h = cs->monitor[0].height_px;
	meta.opts = a->eo;
	rc = fitio_write_envmatte(a->out, &em, &blocks, &meta, err);
	if (!rc) {
		const struct em_stats *s = &meta.stats;
		printf("envmatte: %zu object pixels (0/1/2 lobes: %zu/%zu/%zu, %zu saturated), "
		       "%zu background, %zu blocks, %zu sweeps, %.3f s (read %.3f, fit %.3f), "
		       "%.0f object px/s\n",
		       s->n_object, s->lobes[0], s->lobes[1], s->lobes[2], s->n_saturated,
		       s->n_background, s->n_blocks, s->n_sweeps, meta.seconds, s->seconds_read,
		       s->seconds_fit, s->n_object / (meta.seconds > 0 ? meta.seconds : 1e-9));
	}
out:
	img_free(&alpha);
	img_free(&em);
	img_free(&blocks);
	return rc;
}

static int run_pca(const struct capture_set *cs, struct args *a, struct vt_err *err)
{
	struct vt_image alpha = { 0 }, mask = { 0 };
	struct pca_model m;
	char path[PATH_MAX];
	bool have;
	int rc = load_alpha(a->mask, a->out, &alpha, &have, err);
	if (rc)
		return rc;
	if (have) { /* the silhouette channel */
		if ((rc = img_alloc(&mask, alpha.width, alpha.height, 1, err)))
			goto out;
		for (size_t p = 0; p < alpha.width * alpha.height; p++)
			mask.data[p] = alpha.data[p * alpha.channels + (alpha.channels > 1)];
	}
	double t0 = now_s();
	if ((rc = pca_run(cs, have ? &mask : NULL, &a->po, &m, err)))
		goto out;
	double t1 = now_s();
	snprintf(path, sizeof(path), "%s/pca.bin", a->out);
	if (!(rc = af_mkdirs(a->out, err)) && !(rc = pca_write(path, &m, err))) {
		size_t over = 0;
		for (size_t b = 0; b < m.n_blocks; b++)
			over += m.block[b].rms_error > m.rms_bound * (1 + 1e-6);
		printf("pca: %zu blocks of %u images, mean k %.2f, RMS %.4g (bound %.4g = %.3g of "
		       "mean radiance %.4g), %zu blocks over the bound, compression %.1fx, %.3f s\n",
		       m.n_blocks, m.n_images, pca_mean_k(&m), m.rms_error, m.rms_bound,
		       a->po.rms_rel, m.mean_radiance, over, pca_compression_ratio(&m), t1 - t0);
	}
	pca_free(&m);
out:
	img_free(&alpha);
	img_free(&mask);
	return rc;
}

static int run_composite(struct args *a, struct vt_err *err)
{
	struct vt_image alpha = { 0 }, em = { 0 }, B = { 0 }, out = { 0 };
	struct fitio_em_meta meta;
	struct pattern pat = { 0 };
	char path[PATH_MAX];
	int rc;

	if (!a->backdrop)
		return vt_errf(err, -VT_EUSAGE, "composite needs --backdrop IMAGE");
	snprintf(path, sizeof(path), "%s/alpha.exr", a->in);
	if ((rc = fitio_read_alpha(path, &alpha, err)) ||
	    (rc = fitio_read_envmatte(a->in, &em, &meta, err)))
		goto out;
	pat.kind = PAT_IMAGE;
	if (strlen(a->backdrop) >= sizeof(pat.file)) {
		rc = vt_errf(err, -ENAMETOOLONG, "backdrop path too long");
		goto out;
	}
	snprintf(pat.file, sizeof(pat.file), "%s", a->backdrop);
	if (meta.mon_w && meta.mon_h) {
		if ((rc = pat_render(&pat, meta.mon_w, meta.mon_h, &B, err)))
			goto out;
	} else {
		size_t n = strlen(a->backdrop);
		if (n > 4 && !strcasecmp(a->backdrop + n - 4, ".png"))
			rc = pngio_read(a->backdrop, false, &B, err);
		else
			rc = exrio_read_rgb(a->backdrop, &B, err);
		if (rc)
			goto out;
	}
	double t0 = now_s();
	if ((rc = comp_view(&alpha, &em, &B, &out, err)))
		goto out;
	double t1 = now_s();
	rc = exrio_write_rgb(a->out, &out, NULL, err);
	if (!rc)
		printf("composite: %zux%zu in front of %s (%zux%zu) in %.3f s -> %s\n", out.width,
		       out.height, a->backdrop, B.width, B.height, t1 - t0, a->out);
out:
	img_free(&alpha);
	img_free(&em);
	img_free(&B);
	img_free(&out);
	return rc;
}

int main(int argc, char **argv)
{
	struct args a;
	struct capture_set cs;
	struct vt_err err = { "" };
	int rc;

	if (argc >= 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")))
		return usage(NULL), 0;
	if (parse(argc, argv, &a))
		return usage("bad arguments");
	if (!strcmp(a.stage, "composite")) {
		rc = run_composite(&a, &err);
		goto done;
	}
	if (strcmp(a.stage, "alpha") && strcmp(a.stage, "envmatte") && strcmp(a.stage, "pca") &&
	    strcmp(a.stage, "all"))
		return usage("unknown stage");
	if ((rc = cs_load(a.in, &cs, &err)))
		goto done;
	bool all = !strcmp(a.stage, "all");
	rc = 0;
	if (!rc && (all || !strcmp(a.stage, "alpha")))
		rc = run_alpha(&cs, &a, &err);
	if (!rc && (all || !strcmp(a.stage, "envmatte")))
		rc = run_envmatte(&cs, &a, &err);
	if (!rc && (all || !strcmp(a.stage, "pca")))
		rc = run_pca(&cs, &a, &err);
	cs_free(&cs);
done:
	if (rc) {
		fprintf(stderr, "scanfit: %s\n", vt_err_msg(&err, rc));
		return 1;
	}
	return 0;
}
