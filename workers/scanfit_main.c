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
 *   (any stage: --no-variance fits as if the captures had no "variance"
 *    channels: envmatte unweighted, no PCA noise floor, alpha's constants)
 *   scanfit composite FIT_DIR --backdrop IMAGE --out FILE
 *   scanfit jobs      SPOOL [--json] [--phase 0|1|2]
 *   scanfit run       SPOOL JOB [--threads N] [--wait S]
 *   scanfit complete  SPOOL
 *
 * jobs lists the fitting jobs a spool still needs (workers/joblist.h), one a
 * line, "STAGE pPPP cC" or "hull", in phases: 0 the alpha jobs, 1 the stages
 * that read their results, 2 the hull; --json one object per line. run runs
 * one of them (JOB as listed, in one word or three), the pool's code, safe to
 * run twice at once (the second waits on the job's lock, up to --wait S,
 * default 3600, then finds it done); exit 0 also when it was done already or
 * the set lacks the stage's images (a line says which). complete writes
 * SPOOL/model/complete.json once no job is needed (exit 1 while some are).
 * The Slurm job arrays (etc/slurm/fit.sbatch) are these three commands.
 *   scanfit calibrate SET --out DIR [--rig NOMINAL] [--threads N] [--pitch-prior MM] [--quiet]
 *                     the whole calibration of a calibration set from the nominal
 *                     rig (workers/calib_chain.h): DIR/rig.json,
 *                     DIR/calibration-report.json and .md; progress on stderr
 *
 * envmatte uses DIR/alpha.exr (or --alpha) for its object pixels when present;
 * pca uses the silhouette likewise for its blocks. The stages are the worker
 * pool's table (workers/job.h, job_run_opts): one implementation, so pool and
 * scanfit write the same files byte for byte. One summary line per stage
 * on stdout; errors on stderr as "scanfit: what failed: where"; exit status 0,
 * 1 (failure) or 2 (usage: an unknown option, or a value that is not a
 * finite number in the option's range, lib/cliarg.h, named in the message).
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
#include "lib/blasthreads.h"
#include "lib/capture_set.h"
#include "lib/cliarg.h"
#include "lib/exrio.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/pattern.h"
#include "lib/pngio.h"
#include "workers/alpha.h"
#include "workers/calib_chain.h"
#include "workers/composite.h"
#include "workers/envmatte.h"
#include "workers/fitio.h"
#include "workers/job.h"
#include "workers/joblist.h"
#include "workers/pca.h"

/* The usage on stderr after why (a usage error, 2), or on stdout for --help (why NULL). */
static int usage(const char *why)
{
	if (why)
		fprintf(stderr, "scanfit: %s\n", why);
	fprintf(why ? stderr : stdout,
		"usage: scanfit alpha|envmatte|pca|all CAPTURE_SET_DIR --out DIR [options]\n"
		"       scanfit composite FIT_DIR --backdrop IMAGE --out FILE\n"
		"       scanfit jobs SPOOL [--json] [--phase 0|1|2]\n"
		"       scanfit run SPOOL JOB [--threads N] [--wait S]   (JOB: \"alpha p000 c3\", \"hull\")\n"
		"       scanfit complete SPOOL\n"
		"       scanfit calibrate SET --out DIR [--rig NOMINAL (etc/rig-nominal.json)] [--threads N]\n"
		"                 [--pitch-prior MM (monitors' datasheet pitch, held)] [--quiet]\n"
		"alpha:    --alpha-t A (0.05)  --n-e N (50 per 640x480 of image area)\n"
		"envmatte: --alpha FILE  --max-iter N (10)  --lobes 1|2 (2)  --sweep-step K (1)\n"
		"          --directions MASK (all; bit g = direction group g)  --no-active-set\n"
		"          --split-direct  --threads N\n"
		"pca:      --rms R (0.01 of the mean radiance)  --global  --mask FILE\n"
		"any:      --no-variance  (ignore the captures' variance channels: envmatte\n"
		"          unweighted, no PCA noise floor, alpha's constant floors)\n");
	return 2;
}

struct args {
	const char *stage, *in, *out, *backdrop;
	struct job_opts jo;     /* the stages' options (workers/job.h) */
};

/* Options of the stages; numbers are parsed strictly (lib/cliarg.h). */
static int parse_opt(const char *k, const char *val, struct args *a, struct vt_err *err)
{
	struct job_opts *jo = &a->jo;
	long l = 0;
	int rc;

	if (!strcmp(k, "--alpha-t"))
		return cliarg_double(k, val, 0, 1, &jo->alpha.alpha_t, err);
	if (!strcmp(k, "--rms"))
		return cliarg_double(k, val, 1e-9, 1, &jo->pca.rms_rel, err);
	if (!strcmp(k, "--threads"))
		return cliarg_int(k, val, 1, 64, &jo->threads, err);
	if (!strcmp(k, "--max-iter"))
		return cliarg_int(k, val, 1, 1000, &jo->em.max_iter, err);
	if (!strcmp(k, "--lobes"))
		return cliarg_int(k, val, 1, 2, &jo->em.max_lobes, err);
	if (!strcmp(k, "--n-e")) {
		if (!(rc = cliarg_long(k, val, 0, 1000000000, &l, err)))
			jo->alpha.n_e = (size_t)l;
	} else if (!strcmp(k, "--sweep-step")) {
		if (!(rc = cliarg_long(k, val, 1, 1000, &l, err)))
			jo->em.sweep_step = (size_t)l;
	} else if (!strcmp(k, "--directions")) {
		if (!(rc = cliarg_long(k, val, 1, 65535, &l, err)))
			jo->em.dir_mask = (unsigned)l;
	} else {
		rc = vt_errf(err, -VT_EUSAGE, "unknown option %s", k);
	}
	return rc;
}

/* The command line into a; -VT_EUSAGE with the option named in err. */
static int parse(int argc, char **argv, struct args *a, struct vt_err *err)
{
	static const char *const flags[] = { "--no-active-set", "--split-direct", "--global",
					     "--no-variance" };
	int rc;

	memset(a, 0, sizeof(*a));
	job_opts_default(&a->jo);
	if (argc < 3)
		return vt_errf(err, -VT_EUSAGE, "expected a stage and a folder");
	a->stage = argv[1];
	a->in = argv[2];
	for (int i = 3; i < argc; i++) {
		const char *k = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
		size_t f;
		for (f = 0; f < 4 && strcmp(k, flags[f]); f++)
			;
		if (f == 0)
			a->jo.em.active_set = false;
		else if (f == 1)
			a->jo.em.split_direct = true;
		else if (f == 2)
			a->jo.pca.global_budget = true;
		else if (f == 3) /* the fits as before the merge's variance */
			a->jo.em.use_variance = a->jo.pca.noise_from_captures =
				a->jo.alpha.use_variance = false;
		if (f < 4)
			continue;
		if (!val)
			return vt_errf(err, -VT_EUSAGE, "%s needs a value", k);
		i++;
		if (!strcmp(k, "--out"))
			a->out = val;
		else if (!strcmp(k, "--alpha"))
			a->jo.alpha_file = val;
		else if (!strcmp(k, "--mask"))
			a->jo.mask_file = val;
		else if (!strcmp(k, "--backdrop"))
			a->backdrop = val;
		else if ((rc = parse_opt(k, val, a, err)))
			return rc;
	}
	return a->out ? 0 : vt_errf(err, -VT_EUSAGE, "--out is missing");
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
	double t0 = mono_s();
	if ((rc = comp_view(&alpha, &em, &B, &out, err)))
		goto out;
	double t1 = mono_s();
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

/* scanfit jobs SPOOL [--json] [--phase P] */
static int cmd_jobs(int argc, char **argv)
{
	struct vt_err err = { "" };
	struct jl_list l;
	bool json = false;
	int phase = -1, rc;

	for (int i = 3; i < argc; i++) {
		if (!strcmp(argv[i], "--json"))
			json = true;
		else if (!strcmp(argv[i], "--phase") && i + 1 < argc) {
			if (cliarg_int("--phase", argv[++i], 0, 2, &phase, &err))
				return usage(err.msg);
		} else {
			snprintf(err.msg, sizeof(err.msg), "jobs: unknown option %s", argv[i]);
			return usage(err.msg);
		}
	}
	if ((rc = jl_needed(argv[2], &l, NULL, &err))) {
		fprintf(stderr, "scanfit: jobs %s: %s\n", argv[2], vt_err_msg(&err, rc));
		return 1;
	}
	for (size_t i = 0; i < l.n; i++) {
		char line[128];
		if (phase >= 0 && l.job[i].phase != phase)
			continue;
		if (json) {
			json_t *o = jl_job_json(argv[2], &l.job[i]);
			char *t = o ? json_dumps(o, JSON_COMPACT) : NULL;
			printf("%s\n", t ? t : "{}");
			free(t);
			json_decref(o);
		} else {
			jl_format(&l.job[i], line, sizeof(line));
			printf("%s\n", line);
		}
	}
	jl_list_free(&l);
	return 0;
}

/* scanfit run SPOOL JOB... [--threads N] [--wait S] */
static int cmd_run(int argc, char **argv)
{
	struct vt_err err = { "" };
	struct jl_run_opts o = { 0, 3600, "cli", NULL };
	enum jl_outcome how;
	struct jl_job job;
	char words[160] = "", line[2048], id[64];
	const char *aj = getenv("SLURM_ARRAY_JOB_ID"), *at = getenv("SLURM_ARRAY_TASK_ID");
	const char *sj = getenv("SLURM_JOB_ID");
	int rc;

	for (int i = 3; i < argc; i++) {
		if (!strcmp(argv[i], "--threads") && i + 1 < argc) {
			if (cliarg_int("--threads", argv[++i], 1, 256, &o.threads, &err))
				return usage(err.msg);
		} else if (!strcmp(argv[i], "--wait") && i + 1 < argc) {
			if (cliarg_long("--wait", argv[++i], 0, 604800, &o.wait_s, &err))
				return usage(err.msg);
		} else if (argv[i][0] == '-') {
			snprintf(err.msg, sizeof(err.msg), "run: unknown option %s", argv[i]);
			return usage(err.msg);
		} else if (strlen(words) + strlen(argv[i]) + 2 < sizeof(words)) {
			strcat(strcat(words, *words ? " " : ""), argv[i]);
		}
	}
	if ((rc = jl_parse(words, &job, &err)))
		return usage(err.msg);
	if (sj) { /* inside Slurm: the task's id goes into the record */
		o.backend = "slurm";
		if (aj && at)
			snprintf(id, sizeof(id), "%s_%s", aj, at);
		else
			snprintf(id, sizeof(id), "%s", sj);
		o.backend_id = id;
	}
	jl_format(&job, words, sizeof(words));
	rc = jl_run(argv[2], &job, &o, &how, line, sizeof(line), &err);
	if (rc) {
		fprintf(stderr, "scanfit: run %s: %s\n", words, vt_err_msg(&err, rc));
		return 1;
	}
	if (how == JL_ALREADY)
		printf("%s: done already\n", words);
	else if (how == JL_SKIPPED)
		printf("%s: skipped: the capture set has no images for it\n", words);
	else
		printf("%s\n", line);
	return 0;
}

/* scanfit calibrate SET --out DIR [--rig NOMINAL] [--threads N] */
static int run_calibrate(int argc, char **argv)
{
	const char *set = NULL, *out = NULL, *rig = "etc/rig-nominal.json";
	struct vt_err err = { "" };
	double threads = 0, prior = 0;
	int rc, quiet = 0;

	for (int i = 2; i < argc; i++) {
		if (!strcmp(argv[i], "--quiet")) {
			quiet = 1;
			continue;
		}
		if (argv[i][0] != '-') {
			if (set)
				return usage("calibrate: one SET only");
			set = argv[i];
			continue;
		}
		if (i + 1 >= argc)
			return usage("calibrate: an option needs a value");
		if (!strcmp(argv[i], "--out"))
			out = argv[++i];
		else if (!strcmp(argv[i], "--rig"))
			rig = argv[++i];
		else if (!strcmp(argv[i], "--threads")) {
			if (cliarg_double("--threads", argv[++i], 0, 256, &threads, &err))
				return usage(err.msg);
		} else if (!strcmp(argv[i], "--pitch-prior")) {
			if (cliarg_double("--pitch-prior", argv[++i], 0.001, 100, &prior, &err))
				return usage(err.msg);
		} else
			return usage("calibrate: unknown option");
	}
	if (!set || !out)
		return usage("calibrate: SET and --out DIR are required");
	struct calib_chain_opts co = { (int)threads, prior, quiet, stdout };
	if ((rc = calib_chain_run(set, rig, out, &co, &err))) {
		fprintf(stderr, "scanfit: calibrate: %s\n", vt_err_msg(&err, rc));
		return 1;
	}
	return 0;
}

int main(int argc, char **argv)
{
	struct args a;
	struct vt_err err = { "" };
	int rc;

	/* no stage waits on BLAS threads: their start-up spin was 10-30 % of a stage's CPU (lib/blasthreads.h) */
	blasthreads_park();
	if (argc >= 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")))
		return usage(NULL), 0;
	if (argc >= 3 && !strcmp(argv[1], "jobs"))
		return cmd_jobs(argc, argv);
	if (argc >= 4 && !strcmp(argv[1], "run"))
		return cmd_run(argc, argv);
	if (argc == 3 && !strcmp(argv[1], "complete")) {
		if ((rc = jl_complete(argv[2], &err))) {
			fprintf(stderr, "scanfit: complete: %s\n", vt_err_msg(&err, rc));
			return 1;
		}
		printf("%s: model complete\n", argv[2]);
		return 0;
	}
	if (argc >= 2 && !strcmp(argv[1], "calibrate"))
		return run_calibrate(argc, argv);
	if (parse(argc, argv, &a, &err))
		return usage(err.msg);
	if (!strcmp(a.stage, "composite")) {
		rc = run_composite(&a, &err);
		goto done;
	}
	bool every = !strcmp(a.stage, "all");
	if (!every && job_viewpoint_stage_index(a.stage) < 0)
		return usage("unknown stage");
	/* the pool's stage table (workers/job.h): the same code, the same files, in its order */
	rc = 0;
	for (size_t i = 0; i < JOB_VIEWPOINT_STAGES && !rc; i++) {
		const char *name = job_viewpoint_stage(i)->name;
		char line[1024];
		if (!every && strcmp(a.stage, name))
			continue;
		if (!(rc = job_run_opts(name, a.in, a.out, &a.jo, line, sizeof(line), &err)))
			printf("%s\n", line);
	}
done:
	if (rc) {
		fprintf(stderr, "scanfit: %s\n", vt_err_msg(&err, rc));
		return 1;
	}
	return 0;
}
