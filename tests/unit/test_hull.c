/*
 * Opacity hull: the visual hull of an analytic sphere seen by the simulated
 * rig, hull.bin (round trip, corrupt and truncated files, and files with
 * valid CRCs but a field outside its documented bounds).
 */
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <sys/stat.h>

#include "check.h"
#include "lib/crc32.h"
#include "lib/rig.h"
#include "render/hull.h"
#include "render/hullio.h"

#define NPOS 4
#define W 80
#define H 60

static const struct vec3 C0 = { 0, 0, 45 };
static const double R0 = 40;

static struct rig rig;
static struct vt_image sil[NPOS * 6];
static struct hull_view views[NPOS * 6];
static size_t n_views;

static bool ray_hits_sphere(struct vec3 o, struct vec3 d, struct vec3 c, double r)
{
	struct vec3 oc = v3_sub(o, c);
	double b = v3_dot(oc, d), q = v3_dot(oc, oc) - r * r;
	return b * b - q >= 0 && (-b + sqrt(fmax(0, b * b - q))) > 0;
}

/* Silhouette of a sphere: 4x4 supersampled coverage > 0.5. */
static void make_sil(const struct rig_camera *cam, struct vec3 c, double r, struct vt_image *s)
{
	img_alloc(s, cam->width, cam->height, 1, NULL);
	for (size_t y = 0; y < cam->height; y++)
		for (size_t x = 0; x < cam->width; x++) {
			int hits = 0;
			for (int k = 0; k < 16; k++) {
				struct vec3 o, d;
				rig_camera_ray(cam, (double)x + (k % 4 + 0.5) / 4, (double)y + (k / 4 + 0.5) / 4,
					       &o, &d);
				hits += ray_hits_sphere(o, d, c, r);
			}
			img_px(s, x, y)[0] = hits > 8 ? 1.0f : 0.0f;
		}
}

static int setup(void)
{
	if (rig_load("etc/rig-sim.json", &rig, NULL))
		return -1;
	n_views = 0;
	for (int p = 0; p < NPOS; p++)
		for (size_t c = 0; c < rig.n_cameras; c++) {
			struct hull_view *v = &views[n_views];
			struct rig_camera cam = rig.cam[c];
			rig_camera_resize(&cam, W, H, NULL);
			v->turntable_deg = 90.0 * p;
			hull_camera_to_object(&cam, v->turntable_deg, &v->cam);
			make_sil(&v->cam, C0, R0, &sil[n_views]);
			v->sil = &sil[n_views];
			v->sil_channel = 0;
			v->pos = p;
			v->camera = (int)c;
			n_views++;
		}
	return 0;
}

static struct hull hull;

static void test_camera_to_object(void)
{
	/* a lab point seen by the lab camera at turntable 30 deg is the object point rotated by -30 */
	struct rig_camera obj;
	struct vec3 lab_p = v3(10, -20, 60);
	struct mat3 to_obj = m3_rot_z(-30 * VT_PI / 180);
	double x0, y0, x1, y1;
	hull_camera_to_object(&rig.cam[1], 30, &obj);
	CHECK(rig_camera_project(&rig.cam[1], lab_p, &x0, &y0));
	CHECK(rig_camera_project(&obj, m3_apply(&to_obj, lab_p), &x1, &y1));
	CHECK_NEAR(x0, x1, 1e-9);
	CHECK_NEAR(y0, y1, 1e-9);
}

static void test_sphere_hull(void)
{
	struct hull_opts o;
	hull_opts_default(&o);
	o.resolution = 96;
	CHECK_OK(hull_build(views, n_views, &o, &hull, NULL));
	CHECK(hull.n_points > 2000);
	CHECK(hull.n_views == n_views);
	double min_d = 1e9, sum_dev = 0, sum_dot = 0;
	size_t near = 0;
	for (size_t i = 0; i < hull.n_points; i++) {
		struct vec3 p = v3(hull.pt[i].p[0], hull.pt[i].p[1], hull.pt[i].p[2]);
		struct vec3 n = v3(hull.pt[i].n[0], hull.pt[i].n[1], hull.pt[i].n[2]);
		struct vec3 rad = v3_sub(p, C0);
		double d = v3_len(rad);
		min_d = fmin(min_d, d);
		sum_dev += fabs(d - R0);
		near += fabs(d - R0) < 2.0;
		sum_dot += v3_dot(n, v3_scale(rad, 1 / d));
		CHECK(hull.pt[i].radius > 0 && hull.pt[i].radius < 3 * hull.spacing);
	}
	/* the visual hull contains the object up to 0.75 px of the silhouettes (4.7 mm/px here) */
	CHECK(min_d > R0 - 3.5);
	/* and hugs it: 24 views leave a small excess, largest underneath (no camera below) */
	CHECK(sum_dev / (double)hull.n_points < 2.5);
	CHECK((double)near / (double)hull.n_points > 0.6);
	CHECK(sum_dot / (double)hull.n_points > 0.95);
	double inside[3] = { C0.x, C0.y, C0.z }, outside[3] = { C0.x + 60, C0.y, C0.z };
	CHECK(hull_occupancy(&hull, inside) > 0.99);
	CHECK(hull_occupancy(&hull, outside) < 0.01);
	printf("  sphere hull: %zu points, h %.2f mm, mean |d - r| %.2f mm, min d %.2f, mean n.r %.3f\n",
	       hull.n_points, hull.spacing, sum_dev / (double)hull.n_points, min_d,
	       sum_dot / (double)hull.n_points);
}

static void test_visibility(void)
{
	if (!hull.n_points)
		{ SKIP("no hull"); return; }
	/* the point facing camera 0 at position 0 (towards -y) and the one facing away */
	size_t front = 0, back = 0;
	double best_f = -2, best_b = -2;
	for (size_t i = 0; i < hull.n_points; i++) {
		double ny = hull.pt[i].n[1], dz = fabs(hull.pt[i].p[2] - C0.z);
		if (dz > 10)
			continue;
		if (-ny > best_f)
			best_f = -ny, front = i;
		if (ny > best_b)
			best_b = ny, back = i;
	}
	size_t v_p0c0 = 0, v_p2c0 = 2 * rig.n_cameras; /* position 2 = 180 deg */
	CHECK(hull_visible(&hull, front, v_p0c0));
	CHECK(!hull_visible(&hull, back, v_p0c0));
	CHECK(hull_visible(&hull, back, v_p2c0));
	CHECK(!hull_visible(&hull, front, v_p2c0));
	/* every point is seen by some viewpoint except, possibly, underneath */
	size_t unseen = 0;
	for (size_t i = 0; i < hull.n_points; i++) {
		bool any = false;
		for (size_t v = 0; v < hull.n_views && !any; v++)
			any = hull_visible(&hull, i, v);
		unseen += !any && hull.pt[i].p[2] > C0.z - 20;
	}
	CHECK(unseen < hull.n_points / 100);
}

static void test_hullio_roundtrip(void)
{
	char path[300];
	struct hull back;
	struct vt_err err = { "" };
	if (!hull.n_points)
		{ SKIP("no hull"); return; }
	snprintf(path, sizeof(path), "%s/hull.bin", check_tmpdir());
	CHECK_OK(hullio_write(path, &hull, &err));
	CHECK_OK(hullio_read(path, &back, &err));
	CHECK(back.n_points == hull.n_points && back.n_views == hull.n_views);
	CHECK(!memcmp(back.pt, hull.pt, hull.n_points * sizeof(*hull.pt)));
	CHECK(!memcmp(back.vis, hull.vis, hull.n_points * hull.vis_words * 8));
	CHECK(back.view[7].camera == hull.view[7].camera && back.view[7].pos == hull.view[7].pos);
	CHECK(back.spacing == hull.spacing && back.dim[2] == hull.dim[2]);
	hull_free(&back);
}

static int rewrite(const char *path, long at, int byte, long truncate_to)
{
	FILE *f = fopen(path, "r+b");
	if (!f)
		return -1;
	if (at >= 0) {
		fseek(f, at, SEEK_SET);
		int c = fgetc(f);
		fseek(f, at, SEEK_SET);
		fputc(byte >= 0 ? byte : (c ^ 0x5a), f);
	}
	fclose(f);
	if (truncate_to >= 0 && truncate(path, truncate_to))
		return -1;
	return 0;
}

static void test_hullio_corrupt(void)
{
	char path[300];
	struct hull back;
	struct vt_err err = { "" };
	struct stat st;
	if (!hull.n_points)
		{ SKIP("no hull"); return; }
	const char *dir = check_tmpdir();
	snprintf(path, sizeof(path), "%s/hull.bin", dir);
	/* missing */
	CHECK(hullio_read(path, &back, &err) == -VT_EMISSING);
	CHECK(strstr(err.msg, "cannot open") != NULL);
	CHECK_OK(hullio_write(path, &hull, &err));
	CHECK(stat(path, &st) == 0);
	/* a flipped byte in the points */
	CHECK(rewrite(path, 128 + 16 * (long)hull.n_views + 4 + 100, -1, -1) == 0);
	CHECK(hullio_read(path, &back, &err) == -VT_ECORRUPT);
	CHECK(strstr(err.msg, "point section CRC") != NULL);
	CHECK(back.pt == NULL && back.n_points == 0);
	/* a flipped byte in the header */
	CHECK_OK(hullio_write(path, &hull, &err));
	CHECK(rewrite(path, 20, -1, -1) == 0);
	CHECK(hullio_read(path, &back, &err) == -VT_ECORRUPT);
	CHECK(strstr(err.msg, "header") != NULL);
	/* truncated */
	CHECK_OK(hullio_write(path, &hull, &err));
	CHECK(rewrite(path, -1, 0, (long)st.st_size - 7) == 0);
	CHECK(hullio_read(path, &back, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "truncated") != NULL);
	CHECK(rewrite(path, -1, 0, 50) == 0);
	CHECK(hullio_read(path, &back, &err) == -VT_EFORMAT);
	/* not a hull file */
	CHECK_OK(hullio_write(path, &hull, &err));
	CHECK(rewrite(path, 0, 'X', -1) == 0);
	CHECK(hullio_read(path, &back, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "bad magic") != NULL);
	printf("  last message: %s\n", err.msg);
}

/*
 * Put n bytes at offset off of the file and give the section holding them
 * (header, viewpoints, points, visibility) a valid CRC again: only the bounds
 * checks can catch what follows.
 */
static int patch(const char *path, const struct hull *h, long off, const void *bytes, size_t n)
{
	long start[4], len[4];
	start[0] = 0, len[0] = 124;
	start[1] = 128, len[1] = 16 * (long)h->n_views;
	start[2] = start[1] + len[1] + 4, len[2] = 32 * (long)h->n_points;
	start[3] = start[2] + len[2] + 4, len[3] = 8 * (long)(h->n_points * h->vis_words);
	FILE *f = fopen(path, "r+b");
	if (!f)
		return -1;
	int rc = fseek(f, off, SEEK_SET) || fwrite(bytes, 1, n, f) != n;
	for (int s = 0; s < 4 && !rc; s++) {
		if (off < start[s] || off >= start[s] + len[s])
			continue;
		uint8_t *buf = malloc((size_t)len[s]);
		rc = !buf || fseek(f, start[s], SEEK_SET) || fread(buf, 1, (size_t)len[s], f) != (size_t)len[s];
		uint32_t crc = rc ? 0 : vt_crc32(0, buf, (size_t)len[s]);
		rc = rc || fseek(f, start[s] + len[s], SEEK_SET) || fwrite(&crc, 4, 1, f) != 1;
		free(buf);
	}
	return fclose(f) || rc ? -1 : 0;
}

static void test_hullio_bounds(void)
{
	char path[300];
	struct hull back;
	struct vt_err err = { "" };
	if (!hull.n_points)
		{ SKIP("no hull"); return; }
	snprintf(path, sizeof(path), "%s/hull.bin", check_tmpdir());
	const long pts = 128 + 16 * (long)hull.n_views + 4, vis = pts + 32 * (long)hull.n_points + 4;
	const double nan = NAN, huge = 1e30, bmax1 = hull.bmax[1] + 1;
	const float fnan = NAN, fhuge = 1e30f, two = 2;
	const int32_t i99 = 99, im1 = -1, i3600 = 3600;
	const uint32_t u0 = 0, u1 = 1, u3 = 3, u5 = 5, u99999 = 99999;
	const uint64_t u64_0 = 0, u64_big = (uint64_t)1 << 40, spare = (uint64_t)1 << 63;
	const int32_t view0[2] = { hull.view[0].pos, hull.view[0].camera };
	const uint8_t one = 1;
	const struct {
		const char *what;
		long off;
		const void *bytes;
		size_t n;
		const char *msg;
	} t[] = {
		{ "camera 99", 128 + 16 * 7 + 4, &i99, 4, "viewpoint 7: camera 99 outside [0, 15]" },
		{ "camera -1", 128 + 4, &im1, 4, "viewpoint 0: camera -1 outside" },
		{ "position -1", 128 + 16 * 3, &im1, 4, "viewpoint 3: position -1 outside" },
		{ "position 3600", 128 + 16 * 3, &i3600, 4, "viewpoint 3: position 3600 outside" },
		{ "turntable NaN", 128 + 16 * 2 + 8, &nan, 8, "viewpoint 2: turntable angle nan" },
		{ "turntable 1e30", 128 + 16 * 2 + 8, &huge, 8, "viewpoint 2: turntable angle 1e+30" },
		{ "viewpoint twice", 128 + 16 * 1, view0, 8, "viewpoint 1 repeats viewpoint 0" },
		{ "radius 1e30", pts + 32 * 10 + 24, &fhuge, 4, "point 10: radius 1e+30 mm outside" },
		{ "radius NaN", pts + 32 * 11 + 24, &fnan, 4, "point 11: radius nan mm" },
		{ "radius 0", pts + 32 * 11 + 24, &u0, 4, "point 11: radius 0 mm" },
		{ "position NaN", pts + 32 * 12, &fnan, 4, "point 12: position (nan" },
		{ "position 1e30", pts + 32 * 13 + 8, &fhuge, 4, "point 13: position" },
		{ "normal length 2", pts + 32 * 14 + 20, &two, 4, "point 14: normal" },
		{ "axis 3", pts + 32 * 15 + 28, &u3, 4, "point 15: LDI axis 3" },
		{ "n_points 0", 16, &u64_0, 8, "n_points 0 outside" },
		{ "n_points 2^40", 16, &u64_big, 8, "n_points 1099511627776 outside" },
		{ "n_views 0", 24, &u0, 4, "n_views 0 outside" },
		{ "vis_words 5", 28, &u5, 4, "vis_words 5" },
		{ "grid dx 1", 32, &u1, 4, "grid size dx 1 outside" },
		{ "grid dz 99999", 40, &u99999, 4, "grid size dz 99999" },
		{ "resolution 5", 44, &u5, 4, "resolution 5 outside [8, 1024]" },
		{ "resolution 99999", 44, &u99999, 4, "resolution 99999 outside" },
		{ "box min x NaN", 48, &nan, 8, "box x range [nan" },
		{ "box max z 1e30", 72 + 16, &huge, 8, "box z range" },
		{ "box max y off", 72 + 8, &bmax1, 8, "box maximum y" },
		{ "spacing 1e30", 96, &huge, 8, "spacing 1e+30 mm outside" },
		{ "spacing NaN", 96, &nan, 8, "spacing nan mm" },
		{ "reserved byte", 110, &one, 1, "reserved header byte 110" },
		{ "spare visibility bit", vis + 8 * (long)(hull.vis_words - 1), &spare, 8,
		  "visibility bit set past" },
	};
	CHECK(hull.n_views % 64 != 0 && hull.n_views > 8 && hull.n_points > 16);
	for (size_t i = 0; i < sizeof(t) / sizeof(t[0]); i++) {
		CHECK_OK(hullio_write(path, &hull, &err));
		CHECK(patch(path, &hull, t[i].off, t[i].bytes, t[i].n) == 0);
		err.msg[0] = 0;
		int rc = hullio_read(path, &back, &err);
		bool good = (rc == -VT_ERANGE || rc == -VT_EFORMAT) && strstr(err.msg, path) &&
			    strstr(err.msg, t[i].msg) && back.pt == NULL && back.n_points == 0;
		CHECK(good);
		if (!good)
			printf("  %s: rc %d, message \"%s\", wanted \"%s\"\n", t[i].what, rc, err.msg,
			       t[i].msg);
		hull_free(&back);
	}
	/* the patch itself keeps a file readable: an in-bounds value is accepted */
	CHECK_OK(hullio_write(path, &hull, &err));
	const int32_t cam2 = 2;
	CHECK(patch(path, &hull, 128 + 16 * 7 + 4, &cam2, 4) == 0);
	struct hull_view_info v7 = hull.view[7];
	bool clash = false;
	for (size_t v = 0; v < hull.n_views; v++)
		clash |= v != 7 && hull.view[v].pos == v7.pos && hull.view[v].camera == 2;
	if (!clash) {
		CHECK_OK(hullio_read(path, &back, &err));
		CHECK(back.view[7].camera == 2);
		hull_free(&back);
	}
	/* the writer refuses what the reader would */
	struct hull bad = hull;
	struct hull_point *pt = malloc(hull.n_points * sizeof(*pt));
	memcpy(pt, hull.pt, hull.n_points * sizeof(*pt));
	pt[3].radius = 1e30f;
	bad.pt = pt;
	snprintf(path, sizeof(path), "%s/refused.bin", check_tmpdir());
	CHECK(hullio_write(path, &bad, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, "point 3: radius") != NULL);
	struct stat st;
	CHECK(stat(path, &st) != 0);
	free(pt);
	printf("  e.g. %s\n", err.msg);
}

static void test_bad_inputs(void)
{
	struct hull h;
	struct vt_err err = { "" };
	struct hull_opts o;
	hull_opts_default(&o);
	o.resolution = 32;
	CHECK(hull_build(NULL, 0, &o, &h, &err) == -VT_EMISSING);
	/* all silhouettes empty */
	struct vt_image empty = { 0 };
	img_alloc(&empty, W, H, 1, NULL);
	struct hull_view v[2] = { views[0], views[1] };
	v[0].sil = v[1].sil = &empty;
	CHECK(hull_build(v, 2, &o, &h, &err) == -VT_EMISSING);
	/* wrong size */
	struct vt_image small = { 0 };
	img_alloc(&small, W / 2, H / 2, 1, NULL);
	v[0].sil = &small;
	v[1].sil = views[1].sil;
	CHECK(hull_build(v, 2, &o, &h, &err) == -VT_ERANGE);
	/* inconsistent: two views whose silhouettes cannot both hold one object */
	struct vt_image far = { 0 };
	make_sil(&views[0].cam, v3(0, 0, 400), 10, &far); /* far above: off-image, empty */
	struct vt_image off = { 0 };
	img_alloc(&off, W, H, 1, NULL);
	for (size_t x = 0; x < 6; x++)
		for (size_t y = 0; y < 6; y++)
			img_px(&off, x, y)[0] = 1; /* a corner blob */
	v[0] = views[0];
	v[1] = views[3 * 6]; /* the opposite side */
	v[0].sil = &off;
	v[1].sil = &off;
	int rc = hull_build(v, 2, &o, &h, &err);
	CHECK(rc == -VT_ERANGE || (rc == 0 && h.n_points < 50));
	if (!rc)
		hull_free(&h);
	/* absurd resolution */
	o.resolution = 100000;
	CHECK(hull_build(views, n_views, &o, &h, &err) == -VT_ERANGE);
	img_free(&empty);
	img_free(&small);
	img_free(&far);
	img_free(&off);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	if (setup()) {
		printf("FAIL test_hull/setup: cannot load etc/rig-sim.json\n");
		return 1;
	}
	RUN(test_camera_to_object);
	RUN(test_sphere_hull);
	RUN(test_visibility);
	RUN(test_hullio_roundtrip);
	RUN(test_hullio_corrupt);
	RUN(test_hullio_bounds);
	RUN(test_bad_inputs);
	hull_free(&hull);
	for (size_t i = 0; i < n_views; i++)
		img_free(&sil[i]);
	return check_done();
}
