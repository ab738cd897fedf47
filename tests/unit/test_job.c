/*
 * Unit tests of workers/job: the one table of stages that scanfit and the
 * worker pool share. job_run (the pool's entry) and job_run_opts (scanfit's)
 * write the same files byte for byte; the summary line is scanfit's; options
 * reach the stage; unknown stages and bad inputs fail naming stage and input.
 */
#include "tests/unit/check.h"

#include <math.h>
#include <sys/stat.h>

#include "lib/exrio.h"
#include "workers/job.h"

#define W 48
#define H 40

static double sinus(double x, double y, int k)
{
	static const double lam[3] = { 37, 61, 97 }, dx[3] = { 1, 0.6, 0 }, dy[3] = { 0, 0.8, 1 };
	return 0.5 + 0.5 * sin(2 * M_PI * (x * dx[k] + y * dy[k]) / lam[k] + k);
}

/* A capture set of 3 backdrops (an opaque disc in front) and 4 light images. */
static int write_set(const char *dir)
{
	struct vt_err err = { "" };
	struct vt_image im;
	char path[600];
	int rc = 0;
	FILE *f;
	if (mkdir(dir, 0755))
		return -1;
	snprintf(path, sizeof(path), "%s/captures.json", dir);
	if (!(f = fopen(path, "w")))
		return -1;
	fprintf(f, "{\"format\": \"vitrine-capture-set\", \"version\": 1, \"camera\": {\"width\": %d, "
		   "\"height\": %d}, \"monitors\": [{\"name\": \"back\", \"width_px\": 96, "
		   "\"height_px\": 80}], \"images\": [",
		W, H);
	for (int k = 0; k < 3; k++)
		fprintf(f, "{\"file\": \"b%d.exr\", \"kind\": \"backdrop\", \"monitor\": \"all\", "
			   "\"wavelength_px\": 37, \"direction\": [1, 0], \"colors\": [[0, 0, 0], "
			   "[1, 1, 1]], \"reference\": \"r%d.exr\"}, ",
			k, k);
	for (int j = 0; j < 4; j++)
		fprintf(f, "%s{\"file\": \"l%d.exr\", \"kind\": \"light\", \"light\": %d, "
			   "\"rotation_deg\": 0}",
			j ? ", " : "", j, j);
	fprintf(f, "]}\n");
	fclose(f);
	img_alloc(&im, W, H, 3, NULL);
	for (int k = 0; k < 3 && !rc; k++)
		for (int pass = 0; pass < 2 && !rc; pass++) {
			for (size_t y = 0; y < H; y++)
				for (size_t x = 0; x < W; x++) {
					double B = sinus(x + 0.5, y + 0.5, k);
					bool in = (x - 24.0) * (x - 24.0) + (y - 20.0) * (y - 20.0) < 144;
					for (int c = 0; c < 3; c++)
						im.data[3 * (y * W + x) + c] =
							(float)(pass == 0 && in ? 0.2 + 0.05 * c : B);
				}
			snprintf(path, sizeof(path), "%s/%c%d.exr", dir, pass ? 'r' : 'b', k);
			rc = exrio_write_rgb(path, &im, NULL, &err);
		}
	for (int j = 0; j < 4 && !rc; j++) {
		for (size_t p = 0; p < W * H * 3; p++)
			im.data[p] = (float)(0.1 + 0.1 * j * (p % 7) / 7.0);
		snprintf(path, sizeof(path), "%s/l%d.exr", dir, j);
		rc = exrio_write_rgb(path, &im, NULL, &err);
	}
	img_free(&im);
	return rc;
}

static bool same_file(const char *a, const char *b)
{
	FILE *f = fopen(a, "rb"), *g = fopen(b, "rb");
	bool same = f && g;
	while (same) {
		int x = fgetc(f), y = fgetc(g);
		same = x == y;
		if (x == EOF || y == EOF)
			break;
	}
	if (f)
		fclose(f);
	if (g)
		fclose(g);
	return same;
}

static void test_one_table(void)
{
	struct job_opts o;
	struct vt_err err = { "" };
	char cs[400], pool[400], cli[400], a[500], b[500], line[1024];
	snprintf(cs, sizeof(cs), "%s/cs", check_tmpdir());
	snprintf(pool, sizeof(pool), "%s/pool", check_tmpdir());
	snprintf(cli, sizeof(cli), "%s/cli", check_tmpdir());
	CHECK_OK(write_set(cs));
	job_opts_default(&o);
	static const char *const stages[2] = { "alpha", "pca" };
	static const char *const files[3] = { "alpha.exr", "fg.exr", "pca.bin" };
	for (int i = 0; i < 2; i++) {
		CHECK_OK(job_run(stages[i], cs, pool, 0, &err));
		CHECK_OK(job_run_opts(stages[i], cs, cli, &o, line, sizeof(line), &err));
		printf("  %s\n", line);
		CHECK(!strncmp(line, stages[i], strlen(stages[i])) && line[strlen(stages[i])] == ':');
	}
	for (int i = 0; i < 3; i++) {
		snprintf(a, sizeof(a), "%s/%s", pool, files[i]);
		snprintf(b, sizeof(b), "%s/%s", cli, files[i]);
		CHECK(same_file(a, b));
	}
	CHECK(strstr(line, "0 blocks over the bound") != NULL);
	/* options reach the stage */
	o.pca.rms_rel = 0.5;
	CHECK_OK(job_run_opts("pca", cs, cli, &o, line, sizeof(line), &err));
	CHECK(strstr(line, "= 0.5 of mean radiance") != NULL);
}

static void test_failures(void)
{
	struct job_opts o;
	struct vt_err err = { "" };
	char line[256] = "x", out[400];
	job_opts_default(&o);
	snprintf(out, sizeof(out), "%s/out", check_tmpdir());
	CHECK(job_run_opts("nope", "/nonexistent", out, &o, line, sizeof(line), &err) ==
	      -VT_EMISSING);
	CHECK(strstr(err.msg, "unknown stage") != NULL);
	CHECK(line[0] == 0);
	CHECK(!job_stage_known("nope") && job_stage_known("alpha") && job_stage_known("pca"));
	CHECK(job_run_opts("alpha", "/nonexistent/cs", out, &o, line, sizeof(line), &err) < 0);
	CHECK(strstr(err.msg, "alpha on /nonexistent/cs") != NULL);
	CHECK(line[0] == 0);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_one_table);
	RUN(test_failures);
	return check_done();
}
