/* Unit tests of lib/: error, image, json_util, vecmath, rng, crc32, parallel, blasthreads, atomic_file. */
#include "tests/unit/check.h"

#include <cblas.h>
#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <sys/stat.h>

#include "lib/atomic_file.h"
#include "lib/blasthreads.h"
#include "lib/crc32.h"
#include "lib/half.h"
#include "lib/image.h"
#include "lib/json_util.h"
#include "lib/parallel.h"
#include "lib/pattern.h"
#include "lib/rng.h"
#include "lib/vecmath.h"

static void test_image_caps(void)
{
	struct vt_image img;
	struct vt_err err = { "" };

	CHECK(img_alloc(&img, 1000000, 1000000, 3, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, "1000000x1000000x3") != NULL);
	CHECK(img_alloc(&img, SIZE_MAX / 2, 4, 1, NULL) == -VT_ERANGE);
	CHECK(img_alloc(&img, 0, 4, 1, NULL) == -VT_ERANGE);
	CHECK_OK(img_alloc(&img, 7, 5, 4, &err));
	CHECK(img_count(&img) == 140);
	img_px(&img, 6, 4)[3] = 2.5f;
	CHECK(img.data[139] == 2.5f);
	img_free(&img);
	img_free(&img); /* twice is fine */
	img_free(NULL);
}

static void test_errors(void)
{
	struct vt_err err = { "" };

	CHECK(strcmp(vt_strerror(-VT_ECORRUPT), "corrupt data") == 0);
	CHECK(strcmp(vt_strerror(-ENOENT), strerror(ENOENT)) == 0);
	CHECK(vt_errf(&err, -VT_ERANGE, "x=%d", 3) == -VT_ERANGE);
	vt_err_prefix(&err, -VT_ERANGE, "in %s", "f.json");
	CHECK(strcmp(err.msg, "in f.json: x=3") == 0);
	CHECK(vt_errf(NULL, -5, "ignored") == -5);
}

static void test_json_fields(void)
{
	json_error_t je;
	json_t *o = json_loads("{\"a\": 2.5, \"n\": 3, \"s\": \"hi\", \"v\": [1, 2, 3], \"bad\": \"x\"}",
			       0, &je);
	struct vt_err err = { "" };
	double d, v[3];
	long n;
	const char *s;
	static const char *const keys[] = { "a", "n", "s", "v", NULL };

	CHECK(o != NULL);
	CHECK_OK(vtj_num(o, "a", 0, 10, &d, "f.json: x", &err));
	CHECK(d == 2.5);
	CHECK(vtj_num(o, "a", 3, 10, &d, "f.json: x", &err) == -VT_ECONFIG);
	CHECK(strstr(err.msg, "f.json: x.a: 2.5 is outside") != NULL);
	CHECK(vtj_num(o, "bad", 0, 1, &d, "f.json: x", &err) == -VT_ECONFIG);
	CHECK(strstr(err.msg, "expected a number, got a string") != NULL);
	CHECK(vtj_num(o, "zz", 0, 1, &d, "f.json: x", &err) == -VT_EMISSING);
	CHECK_OK(vtj_int(o, "n", 0, 5, &n, "w", &err));
	CHECK(n == 3);
	CHECK(vtj_int(o, "a", 0, 5, &n, "w", &err) == -VT_ECONFIG);
	CHECK_OK(vtj_str(o, "s", &s, "w", &err));
	CHECK(strcmp(s, "hi") == 0);
	CHECK_OK(vtj_vec(o, "v", 3, 0, 5, v, "w", &err));
	CHECK(v[2] == 3);
	CHECK(vtj_vec(o, "v", 2, 0, 5, v, "w", &err) == -VT_ECONFIG);
	CHECK(vtj_known_keys(o, keys, "f.json", &err) == -VT_ECONFIG);
	CHECK(strcmp(err.msg, "f.json.bad: unknown field") == 0);
	json_decref(o);
}

static void test_json_file_errors(void)
{
	const char *dir = check_tmpdir();
	char path[512];
	struct vt_err err = { "" };
	json_t *o = NULL;

	snprintf(path, sizeof(path), "%s/bad.json", dir);
	FILE *f = fopen(path, "w");
	fputs("{\n  \"a\": 1,\n  \"b\": ]\n}\n", f);
	fclose(f);
	CHECK(vtj_load(path, &o, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, ":3:") != NULL); /* the line is named */
	CHECK(vtj_load("/nonexistent/x.json", &o, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "/nonexistent/x.json") != NULL);

	/* a file that is not JSON: named, its content never quoted (scan.start /etc/shadow) */
	f = fopen(path, "w");
	fputs("root:$6$secrethash:19000:0:99999:7:::\n", f);
	fclose(f);
	CHECK(vtj_load(path, &o, &err) == -VT_EFORMAT && !o);
	CHECK(strstr(err.msg, path) != NULL);
	CHECK(strstr(err.msg, "root") == NULL && strstr(err.msg, "secret") == NULL);

	/* a FIFO is refused at once, never opened for a blocking read (no writer here) */
	snprintf(path, sizeof(path), "%s/plan.fifo", dir);
	CHECK(mkfifo(path, 0600) == 0);
	CHECK(vtj_load(path, &o, &err) == -VT_EFORMAT && !o);
	CHECK(strstr(err.msg, "not a regular file") != NULL && strstr(err.msg, path) != NULL);
	/* a folder, and a file over the size cap */
	CHECK(vtj_load(dir, &o, &err) == -VT_EFORMAT && strstr(err.msg, "a folder") != NULL);
	{
		char *buf = NULL;
		size_t len = 0;
		snprintf(path, sizeof(path), "%s/big.json", dir);
		f = fopen(path, "w");
		fputs("{\"a\": \"0123456789\"}", f);
		fclose(f);
		CHECK(vtj_read_file(path, 8, &buf, &len, &err) == -VT_ERANGE && !buf);
		CHECK(vtj_read_file(path, 64, &buf, &len, &err) == 0 && buf && len == 19);
		free(buf);
	}
}

static void test_vecmath(void)
{
	struct mat3 r = m3_rot_axis(v3_norm(v3(1, 2, 3)), 0.7);
	struct quat q = q_from_m3(&r);
	struct mat3 r2 = q_to_m3(q);
	struct vec3 a = v3(0.3, -1, 2), b = m3_apply(&r, a), c = m3_apply_t(&r, b);

	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			CHECK_NEAR(r.m[i][j], r2.m[i][j], 1e-12);
	CHECK_NEAR(c.x, a.x, 1e-12);
	CHECK_NEAR(c.z, a.z, 1e-12);
	CHECK_NEAR(v3_len(b), v3_len(a), 1e-12);
	struct quat h = q_slerp((struct quat){ 1, 0, 0, 0 }, q_from_axis_angle(v3(0, 0, 1), 1.0), 0.5);
	struct quat e = q_from_axis_angle(v3(0, 0, 1), 0.5);
	CHECK_NEAR(h.w, e.w, 1e-12);
	CHECK_NEAR(h.z, e.z, 1e-12);
	struct vec3 t, bb, n = v3_norm(v3(0.2, -0.3, -0.9));
	v3_basis(n, &t, &bb);
	CHECK_NEAR(v3_dot(t, n), 0, 1e-12);
	CHECK_NEAR(v3_dot(bb, n), 0, 1e-12);
	CHECK_NEAR(v3_dot(t, bb), 0, 1e-12);
	CHECK_NEAR(v3_len(t), 1, 1e-12);
}

static void test_rng_determinism(void)
{
	struct rng a, b;
	double s = 0, s2 = 0;
	const int n = 200000;

	rng_seed(&a, rng_hash(42, 7));
	rng_seed(&b, rng_hash(42, 7));
	for (int i = 0; i < 100; i++)
		CHECK(rng_next(&a) == rng_next(&b));
	for (int i = 0; i < n; i++) {
		double x = rng_normal(&a);
		s += x;
		s2 += x * x;
	}
	CHECK_NEAR(s / n, 0, 0.01);
	CHECK_NEAR(s2 / n, 1, 0.02);
	CHECK(rng_hash(1, 2) != rng_hash(2, 1));
}

static void test_crc32(void)
{
	/* the standard check value of CRC-32 */
	CHECK(vt_crc32(0, "123456789", 9) == 0xCBF43926u);
	CHECK(vt_crc32(vt_crc32(0, "1234", 4), "56789", 5) == 0xCBF43926u);
}

struct sum_ctx {
	double part[64];
};

static void sum_fn(void *ctx, size_t b, size_t e, int thread)
{
	struct sum_ctx *c = ctx;
	for (size_t i = b; i < e; i++)
		c->part[thread] += (double)i;
}

static void test_parallel(void)
{
	struct sum_ctx c;
	double total = 0;

	memset(&c, 0, sizeof(c));
	par_for(100001, 97, 4, sum_fn, &c);
	for (int i = 0; i < 64; i++)
		total += c.part[i];
	CHECK(total == 100000.0 * 100001.0 / 2);
	par_for(0, 10, 2, sum_fn, &c); /* empty range is fine */
}

/* The threads of this process (its /proc/self/task entries). */
static int count_tasks(void)
{
	DIR *d = opendir("/proc/self/task");
	struct dirent *e;
	int n = 0;
	if (!d)
		return -1;
	while ((e = readdir(d)))
		n += e->d_name[0] != '.';
	closedir(d);
	return n;
}

/* 3 x 3 blocks of a 300 x 300 product, by BLAS (threaded at this size). */
static void blas_product(double *c)
{
	enum { N = 300 };
	static double a[N * N], b[N * N];
	for (int i = 0; i < N * N; i++)
		a[i] = (i % 7) * 0.1 - 0.2, b[i] = (i % 5) * 0.3 - 0.5;
	cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, N, N, N, 1, a, N, b, N, 0, c, N);
}

/* Parking stops OpenBLAS's idle server threads; a later call gets them back, same result. */
static void test_blas_park(void)
{
	static double before[300 * 300], after[300 * 300];
	int nb = openblas_get_num_threads(), t0 = count_tasks();
	if (nb < 2 || t0 < 0) {
		SKIP("OpenBLAS runs on one thread here (or no /proc)");
		return;
	}
	blas_product(before);
	t0 = count_tasks(); /* the caller and nb - 1 server threads */
	blasthreads_park();
	CHECK(count_tasks() == t0 - (nb - 1));
	blasthreads_park(); /* twice is fine */
	blas_product(after);
	CHECK(count_tasks() == t0);
	CHECK(!memcmp(before, after, sizeof(before)));
	CHECK(openblas_get_num_threads() == nb);
}

static void test_atomic_write(void)
{
	const char *dir = check_tmpdir();
	char path[512], tmp[600], sub[512];
	struct stat st;
	struct vt_err err = { "" };

	snprintf(sub, sizeof(sub), "%s/a/b/c", dir);
	CHECK_OK(af_mkdirs(sub, &err));
	CHECK_OK(af_mkdirs(sub, &err));
	snprintf(path, sizeof(path), "%s/file.bin", sub);
	CHECK_OK(af_write(path, "hello", 5, &err));
	CHECK(stat(path, &st) == 0 && st.st_size == 5);
	CHECK_OK(af_tmp_path(path, tmp, sizeof(tmp)));
	CHECK(stat(tmp, &st) != 0); /* no temp left behind */
	CHECK(af_write("/nonexistent-dir/x", "a", 1, &err) == -ENOENT);
	CHECK(strstr(err.msg, "/nonexistent-dir/x.tmp") != NULL);
}

/* a sweep stripe is exp(-t^2 / 2) in float everywhere, the far field (where exp is skipped) included */
static void test_sweep_pattern(void)
{
	struct vt_image im;
	struct vt_err err = { 0 };
	struct pattern p = { 0 };
	size_t bad = 0, zero = 0;

	CHECK_OK(img_alloc(&im, 300, 200, 3, &err));
	p.kind = PAT_SWEEP;
	p.dir[0] = 0.6, p.dir[1] = 0.8;
	p.sigma_px = 2.5, p.offset_px = 97.3;
	p.c1[0] = 1, p.c1[1] = 0.5, p.c1[2] = 1e3;
	CHECK_OK(pat_render_into(&p, &im, &err));
	for (size_t y = 0; y < im.height; y++)
		for (size_t x = 0; x < im.width; x++) {
			double t = ((x + 0.5) * 0.6 + (y + 0.5) * 0.8 - 97.3) / 2.5;
			const float *px = img_px(&im, x, y);
			for (int c = 0; c < 3; c++)
				bad += px[c] != (float)(p.c1[c] * exp(-0.5 * t * t));
			zero += px[2] == 0;
		}
	CHECK(bad == 0);
	CHECK(zero > im.width * im.height / 2); /* most of the monitor is dark */
	img_free(&im);
}

/*
 * Axis-aligned sweeps and sinusoids (rendered once per row or column and
 * copied) and black / white are, bit for bit, the formula of lib/pattern.h
 * at every pixel centre, in both signs of each axis; a direction just off
 * the axis takes the per-pixel path and differs between rows.
 */
static void test_pattern_axes(void)
{
	static const double dirs[][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1e-9}};
	struct vt_image im;
	struct vt_err err = { 0 };
	size_t bad = 0;

	CHECK_OK(img_alloc(&im, 97, 61, 3, &err));
	for (size_t d = 0; d < sizeof(dirs) / sizeof(dirs[0]); d++)
		for (int kind = 0; kind < 4; kind++) {
			struct pattern p = { 0 };
			p.kind = kind == 0 ? PAT_SWEEP : kind == 1 ? PAT_SINUSOID :
				 kind == 2 ? PAT_BLACK : PAT_WHITE;
			p.dir[0] = dirs[d][0], p.dir[1] = dirs[d][1];
			p.sigma_px = 3.5, p.offset_px = dirs[d][0] + dirs[d][1] > 0 ? 40.2 : -30.7;
			p.wavelength_px = 17.3, p.phase = 0.4;
			p.c0[0] = 0.1, p.c0[1] = 0.2, p.c0[2] = 0;
			p.c1[0] = 1, p.c1[1] = 0.5, p.c1[2] = 0.25;
			for (size_t i = 0; i < img_count(&im); i++)
				im.data[i] = NAN; /* every pixel must be written */
			CHECK_OK(pat_render_into(&p, &im, &err));
			for (size_t y = 0; y < im.height; y++)
				for (size_t x = 0; x < im.width; x++) {
					double s = (x + 0.5) * p.dir[0] + (y + 0.5) * p.dir[1], t;
					const float *px = img_px(&im, x, y);
					for (int c = 0; c < 3; c++) {
						float want;
						if (p.kind == PAT_SWEEP) {
							t = (s - p.offset_px) / p.sigma_px;
							want = (float)(p.c1[c] * exp(-0.5 * t * t));
						} else if (p.kind == PAT_SINUSOID) {
							t = 0.5 + 0.5 * sin(2 * VT_PI * s / p.wavelength_px + p.phase);
							want = (float)(p.c0[c] + (p.c1[c] - p.c0[c]) * t);
						} else {
							want = p.kind == PAT_WHITE;
						}
						bad += !(px[c] == want);
					}
				}
		}
	CHECK(bad == 0);
	/* the off-axis sweep is not constant down a column (the per-pixel path ran) */
	struct pattern q = { 0 };
	q.kind = PAT_SINUSOID, q.dir[0] = 1, q.dir[1] = 1e-3, q.wavelength_px = 5;
	q.c1[0] = q.c1[1] = q.c1[2] = 1;
	CHECK_OK(pat_render_into(&q, &im, &err));
	CHECK(img_px(&im, 3, 0)[0] != img_px(&im, 3, 60)[0]);
	q.kind = PAT_IMAGE;
	CHECK(pat_render_into(&q, &im, &err) == -VT_EUSAGE);
	img_free(&im);
}

/* half_round: binary16 as a half EXR channel stores it (daemon/seq_expo meters with it) */
static void test_half_round(void)
{
	static const struct {
		float in, out;
	} cases[] = {
		{ 1.0f, 1.0f },
		{ 1.0f + 1.0f / 2048, 1.0f },                 /* tie: to the even 1.0 */
		{ 1.0f + 3.0f / 2048, 1.0f + 2.0f / 1024 },   /* tie: to the even 1 + 2^-9 */
		{ 1.0f + 1.0f / 2048 + 1.0f / 65536, 1.0f + 1.0f / 1024 }, /* above the tie */
		{ 65504.0f, 65504.0f },                       /* the largest half */
		{ 65519.0f, 65504.0f },
		{ 5.9604645e-8f, 5.9604645e-8f },             /* 2^-24, the smallest subnormal */
		{ 2.9802322e-8f, 0.0f },                      /* 2^-25: tie to the even 0 */
		{ 8.940697e-8f, 1.1920929e-7f },              /* 1.5 x 2^-24: tie to the even 2^-23 */
		{ -3.0f, -3.0f },
		{ 0.1f, 0.099975586f },
	};

	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		float r = half_round(cases[i].in);
		if (r != cases[i].out)
			printf("  half_round(%.9g) = %.9g, wanted %.9g\n", cases[i].in, r, cases[i].out);
		CHECK(r == cases[i].out);
	}
	CHECK(isinf(half_round(65520.0f)) && half_round(65520.0f) > 0);
	CHECK(isinf(half_round(-1e30f)) && half_round(-1e30f) < 0);
	CHECK(isnan(half_round(NAN)));
	CHECK(signbit(half_round(-1e-30f)) && half_round(-1e-30f) == 0.0f);
#ifdef __FLT16_MAX__
	/* the compiler's own conversion, where it has one, on a million floats of every kind */
	{
		uint64_t st = 12345;
		size_t bad = 0;
		for (int i = 0; i < 1000000; i++) {
			uint32_t x;
			float f;
			st = st * 6364136223846793005ull + 1442695040888963407ull;
			x = (uint32_t)(st >> 32);
			memcpy(&f, &x, sizeof(f));
			if (isnan(f))
				continue;
			float a = half_round(f), b = (float)(_Float16)f;
			if (memcmp(&a, &b, sizeof(a)))
				bad++;
		}
		CHECK(bad == 0);
	}
#endif
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_image_caps);
	RUN(test_errors);
	RUN(test_json_fields);
	RUN(test_json_file_errors);
	RUN(test_vecmath);
	RUN(test_half_round);
	RUN(test_rng_determinism);
	RUN(test_crc32);
	RUN(test_parallel);
	RUN(test_blas_park);
	RUN(test_atomic_write);
	RUN(test_sweep_pattern);
	RUN(test_pattern_axes);
	return check_done();
}
