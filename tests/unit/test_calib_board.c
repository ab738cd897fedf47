/* workers/calib_board + tests/sim/calib_scene: the board's picture is found where
 * calib_board.h says; rendered through the true cameras its corners are found
 * within the issue-15 target of their true projection; bad boards are named. */
#include "tests/unit/check.h"

#include "lib/rig.h"
#include "tests/sim/calib_scene.h"
#include "workers/calib_board.h"

/* Detect the board on its own picture: corner id at m + (X, Y) * ppu. */
static void test_picture_layout(void)
{
	struct calib_board b = { 9, 7, 10, 7, 0 };
	struct vt_image pic = { 0 };
	struct calib_corners *c = calloc(1, sizeof(*c));
	struct vt_err err = { "" };

	CHECK_OK(calib_board_draw(&b, 4, 40, &pic, &err));
	CHECK(pic.width == 9 * 40 + 80 && pic.height == 7 * 40 + 80);
	CHECK_OK(calib_board_detect(&b, &pic, 1.0, 0, c, &err));
	CHECK(c->n == calib_board_n_corners(&b));
	for (size_t i = 0; i < c->n; i++) {
		double x, y;
		calib_board_corner(&b, c->id[i], &x, &y);
		CHECK_NEAR(c->px[i], 40 + 4 * x, 0.05);
		CHECK_NEAR(c->py[i], 40 + 4 * y, 0.05);
	}
	img_free(&pic);
	free(c);
}

static void test_bad_boards(void)
{
	struct vt_err err = { "" };
	struct calib_board even = { 9, 6, 10, 7, 0 }, big = { 9, 7, 10, 12, 0 },
			   few = { 21, 21, 10, 7, 0 };
	CHECK(calib_board_check(&even, &err) == -VT_ECONFIG && strstr(err.msg, "odd"));
	CHECK(calib_board_check(&big, &err) == -VT_ECONFIG && strstr(err.msg, "marker"));
	CHECK(calib_board_check(&few, &err) == -VT_ECONFIG && strstr(err.msg, "dictionary"));
	struct vt_image tiny = { 0 };
	struct calib_corners *c = calloc(1, sizeof(*c));
	struct calib_board ok = { 9, 7, 10, 7, 0 };
	CHECK_OK(img_alloc(&tiny, 8, 8, 1, NULL));
	CHECK(calib_board_detect(&ok, &tiny, 1, 0, c, &err) == -VT_ERANGE);
	img_free(&tiny);
	free(c);
}

/* Corners of the wedge board in every true camera, noise on, vs truth. */
static void test_rendered_corners(void)
{
	struct rig rig;
	struct calib_scene s;
	struct vt_err err = { "" };
	struct calib_corners *c = calloc(1, sizeof(*c));
	double sum2 = 0, worst = 0;
	size_t n = 0;

	CHECK_OK(rig_load("etc/rig-sim.json", &rig, &err));
	calib_scene_default(&s);
	CHECK_OK(calib_scene_setup(&s, &err));
	for (size_t k = 0; k < rig.n_cameras; k++) {
		struct calib_lens lens = { 0 };
		struct vt_image dn = { 0 };
		const struct rig_camera *cam = &rig.cam[k];
		double white = (double)((1 << cam->bits) - 1);
		double t_ms = 0.8 * cam->full_well_e / (s.white * cam->e_per_radiance_ms);
		CHECK_OK(calib_lens_prepare(cam, &lens, &err));
		CHECK_OK(calib_scene_capture(&s, &lens, 20, 4, t_ms, 1, 7 + k, 0, &dn, &err));
		CHECK_OK(calib_board_detect(&s.board, &dn, white, 0, c, &err));
		CHECK(c->n >= 20);
		for (size_t i = 0; i < c->n; i++) {
			struct vec3 p = calib_scene_corner(&s, c->id[i]);
			struct mat3 rz = m3_rot_z(20 * (VT_PI / 180));
			double tx, ty;
			CHECK(rig_camera_project(cam, m3_apply(&rz, p), &tx, &ty));
			double e = hypot(c->px[i] - tx, c->py[i] - ty);
			if (e > 0.5) printf("  bad: camera %zu id %d at %.1f,%.1f, truth %.1f,%.1f\n", k, c->id[i], c->px[i], c->py[i], tx, ty);
			sum2 += e * e;
			worst = fmax(worst, e);
			n++;
		}
		printf("  camera %zu: %zu corners, %zu markers\n", k, c->n, c->n_markers);
		img_free(&dn);
		calib_lens_free(&lens);
	}
	double rms = n ? sqrt(sum2 / (double)n) : 1e9;
	printf("  %zu corners: RMS error vs truth %.4f px, max %.4f px (target RMS <= 0.08)\n", n,
	       rms, worst);
	CHECK(rms <= 0.08);
	calib_scene_free(&s);
	free(c);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_picture_layout);
	RUN(test_bad_boards);
	RUN(test_rendered_corners);
	return check_done();
}
