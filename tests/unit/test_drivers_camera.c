/*
 * The camera driver (drivers/camera_aravis.c) against scansim's fake GigE
 * cameras (tests/sim/sim_camera.c) in a private network namespace (this
 * binary re-executes itself under tests/sim/netns.sh): found by serial,
 * configured (RGB8, ROI, gain, software trigger), frames converted back to
 * the sensor's DN scale and equal to the simulator's render within the
 * 8-bit quantisation, two cameras triggered together, lost packets retried
 * and counted, a vanished camera reported (-ENODEV) and reconnected, an
 * exposure bracket shot per camera (every frame equal to the render at its
 * exposure, also after the backdrop changed: the simulator's radiance reuse
 * within a bracket must not outlive the rig state); and the Bayer demosaic
 * on synthetic mosaics.
 */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "drivers/camera_backend.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/pattern.h"
#include "lib/rig.h"
#include "tests/sim/sim_camera.h"
#include "tests/unit/check.h"

#define W 64
#define H 48
#define RIG "etc/rig-sim.json"
#define SCENE "tests/sim/scenes/glass-sphere.json"

static struct {
	struct rig rig;
	struct scene *scene;
	char cache[256];
	struct simtt *tt;
	struct simbd *bd[2];
	struct simbd_writer *wr[2];
	struct simcam_world *world;
	struct simcam *cam[2];
	bool up;
} S;

static int setup(void)
{
	struct vt_err err = {""};
	struct pattern p;
	struct vt_image img = {0};
	uint64_t h = 0x76697472696e65ull;
	double zero = 0;
	int rc;

	if ((rc = rig_load(RIG, &S.rig, &err)) || (rc = scene_load(SCENE, &S.scene, &err)))
		goto fail;
	for (size_t i = 0; i < S.rig.n_cameras; i++)
		if ((rc = rig_camera_resize(&S.rig.cam[i], W, H, &err)))
			goto fail;
	snprintf(S.cache, sizeof(S.cache), "%s/cache", check_tmpdir());
	mkdir(S.cache, 0700);
	struct simtt_opts to = {.name = "object", .rig = S.rig.object_tt, .time_scale = 1,
				.seed = 1, .powerup_deg = 0};
	to.rig.port = 0;
	if ((rc = simtt_start(&to, &S.tt, &err)))
		goto fail;
	for (size_t m = 0; m < S.rig.n_monitors; m++) {
		char name[64];
		snprintf(name, sizeof(name), "/vt-test-cam%d-%s", (int)getpid(), S.rig.mon[m].name);
		if ((rc = simbd_create(name, &S.rig.mon[m], 0.01, &S.bd[m], &err)) ||
		    (rc = simbd_writer_open(name, S.rig.mon[m].width_px, S.rig.mon[m].height_px,
					    &S.wr[m], &err)))
			goto fail;
	}
	tr_hash_file(RIG, &h, NULL);
	tr_hash_file(SCENE, &h, NULL);
	struct simcam_world_opts wo = {.rig = &S.rig, .scene = S.scene, .cache_dir = S.cache,
				       .world_id = h, .spp = 4, .spp_edge = 4, .trace_seed = 1,
				       .n_arc = 1, .arc_deg = {0}, .time_scale = 0.01,
				       .noise = false, .noise_seed = 1, .object_tt = S.tt,
				       .backdrop = {S.bd[0], S.bd[1]}};
	if ((rc = simcam_world_new(&wo, &S.world, &err)) ||
	    (rc = simcam_world_precompute(S.world, &zero, 1, &err)))
		goto fail;
	for (int i = 0; i < 2; i++)
		if ((rc = simcam_start(S.world, i, &S.cam[i], &err)))
			goto fail;
	for (int m = 0; m < 2; m++) {
		if ((rc = pat_parse(m ? "white" : "sinusoid:wavelength=97:dir=1,0:phase=0:c0=0,0,0:c1=1,1,1",
				    &p, &err)) ||
		    (rc = pat_render(&p, S.rig.mon[m].width_px, S.rig.mon[m].height_px, &img, &err)) ||
		    (rc = simbd_writer_publish(S.wr[m], &img, NULL, &err)))
			goto fail;
		img_free(&img);
	}
	/* let the published frames become visible (latency is a fraction of a ms here) */
	struct timespec ts = {0, 20000000};
	nanosleep(&ts, NULL);
	S.up = true;
	return 0;
fail:
	printf("  setup: %s\n", vt_err_msg(&err, rc));
	img_free(&img);
	return rc;
}

static void teardown(void)
{
	for (int i = 0; i < 2; i++)
		simcam_stop(S.cam[i]);
	simcam_world_free(S.world);
	for (int m = 0; m < 2; m++) {
		simbd_writer_close(S.wr[m]);
		simbd_destroy(S.bd[m]);
	}
	simtt_stop(S.tt);
	scene_free(S.scene);
}

static void test_frame_matches_render(void)
{
	struct camera *c = NULL;
	struct vt_image dn = {0}, want = {0};
	struct vt_err err = {{0}};
	double maxd = 0, exposure_us = 8000;
	int rc;

	if (!S.up) {
		CHECK(0);
		return;
	}
	rc = cam_open("aravis", &S.rig.cam[0], 0, 0, 2000, &c, &err);
	CHECK(rc == 0 && c && c->st.connected);
	if (rc) {
		printf("  %s\n", err.msg);
		cam_close(c);
		return;
	}
	CHECK_OK(cam_capture_all(&c, 1, exposure_us, &dn, 3, &err));
	CHECK(dn.width == W && dn.height == H && dn.channels == 3);
	CHECK_OK(simcam_render(S.world, 0, simbd_now_ns(), exposure_us / 1000, 1, &want, NULL, &err));
	/* RGB8 keeps the top 8 of 12 bits: the driver restores the DN scale to +-8 */
	for (size_t i = 0; dn.data && want.data && i < img_count(&want); i++)
		maxd = fmax(maxd, fabs(dn.data[i] - want.data[i]));
	printf("  largest DN difference to the simulator's render: %.2f\n", maxd);
	CHECK(maxd <= 8.01);
	CHECK(c->st.frames == 1 && c->st.retries == 0);
	img_free(&dn);
	img_free(&want);
	cam_close(c);
}

static void test_two_together_and_loss(void)
{
	struct camera *c[2] = {NULL, NULL};
	struct vt_image dn[2] = {{0}, {0}};
	struct vt_err err = {{0}};
	int ok = 0;

	for (int i = 0; i < 2; i++)
		CHECK_OK(cam_open("aravis", &S.rig.cam[i], i, 0, 300, &c[i], &err));
	if (!c[0] || !c[1] || !c[0]->st.connected || !c[1]->st.connected) {
		CHECK(0);
		goto out;
	}
	CHECK_OK(cam_capture_all(c, 2, 4000, dn, 3, &err));
	CHECK(c[0]->st.frames == 1 && c[1]->st.frames == 1);
	{
		/* what one exposure of two cameras costs beyond its (scaled) exposure time */
		struct timespec a, b;
		clock_gettime(CLOCK_MONOTONIC, &a);
		for (int k = 0; k < 20; k++)
			CHECK_OK(cam_capture_all(c, 2, k % 2 ? 1000 : 2000, dn, 3, &err));
		clock_gettime(CLOCK_MONOTONIC, &b);
		printf("  two cameras: %.2f ms per triggered exposure (exposure itself ~0.015 ms)\n",
		       ((b.tv_sec - a.tv_sec) * 1e3 + (b.tv_nsec - a.tv_nsec) / 1e6) / 20);
	}
	/*
	 * lost packets: damaged frames are re-triggered and counted. Aravis asks
	 * for lost packets again and often mends a frame itself, so the captures
	 * go on (a bounded number) until one needed a retry.
	 */
	int n = 0;
	simcam_fault_loss(S.cam[1], 0.15);
	for (; n < 40 && c[1]->st.retries == 0; n++)
		ok += cam_capture_all(c, 2, 4000, dn, 40, &err) == 0;
	simcam_fault_loss(S.cam[1], 0);
	CHECK(ok == n);
	printf("  camera 1 under 15%% packet loss: %d captures, %lu retries, %lu damaged, "
	       "%lu timeouts\n", n, c[1]->st.retries, c[1]->st.bad_buffers, c[1]->st.timeouts);
	CHECK(c[1]->st.retries > 0 && c[1]->st.retries == c[1]->st.bad_buffers + c[1]->st.timeouts);
	CHECK(c[0]->st.retries == 0 && c[0]->st.frames == 21 + (unsigned long)n);
out:
	for (int i = 0; i < 2; i++) {
		img_free(&dn[i]);
		cam_close(c[i]);
	}
}

static void test_vanish_reconnect(void)
{
	struct camera *c = NULL;
	struct vt_image dn = {0};
	struct vt_err err = {{0}};
	int rc = -1;

	CHECK_OK(cam_open("aravis", &S.rig.cam[1], 1, 0, 300, &c, &err));
	if (!c || !c->st.connected) {
		CHECK(0);
		cam_close(c);
		return;
	}
	CHECK_OK(cam_capture_all(&c, 1, 4000, &dn, 2, &err));
	CHECK_OK(simcam_fault_vanish(S.cam[1], 60));
	rc = cam_capture_all(&c, 1, 4000, &dn, 2, &err);
	CHECK(rc == -ENODEV && strstr(err.msg, "VT-GV01"));
	CHECK(!c->st.connected);
	/* still away: reconnecting fails cleanly */
	CHECK(cam_reconnect(c, &err) == -ENODEV);
	CHECK_OK(simcam_fault_vanish(S.cam[1], 0));
	rc = -1;
	for (int i = 0; i < 50 && rc; i++) {
		rc = cam_reconnect(c, &err);
		if (rc) {
			struct timespec ts = {0, 100000000};
			nanosleep(&ts, NULL);
		}
	}
	CHECK(rc == 0 && c->st.reconnects == 1);
	CHECK_OK(cam_capture_all(&c, 1, 4000, &dn, 2, &err));
	img_free(&dn);
	cam_close(c);
}

struct trigger_log {
	int calls[4];
	size_t order[8];
	int n;
};

static void on_trigger(void *arg, size_t j)
{
	struct trigger_log *t = arg;

	if (j < 4)
		t->calls[j]++;
	if (t->n < 8)
		t->order[t->n++] = j;
}

/* Largest DN difference of camera i's bracket frames (dn[i * n + j]) to the renders. */
static double bracket_error(const struct vt_image *dn, int cams, const double *exp_us, size_t n)
{
	struct vt_err err = {{0}};
	double maxd = 0;

	for (int i = 0; i < cams; i++)
		for (size_t j = 0; j < n; j++) {
			struct vt_image want = {0};
			const struct vt_image *got = &dn[(size_t)i * n + j];
			if (simcam_render(S.world, i, simbd_now_ns(), exp_us[j] / 1000, 1, &want, NULL,
					  &err) || !got->data || img_count(got) != img_count(&want)) {
				img_free(&want);
				return INFINITY;
			}
			for (size_t k = 0; k < img_count(&want); k++)
				maxd = fmax(maxd, fabs(got->data[k] - want.data[k]));
			img_free(&want);
		}
	return maxd;
}

struct last_log {
	pthread_mutex_t mu;
	int n[2];
	uint64_t t[2];
};

static void on_last(void *arg, size_t i, uint64_t t_ns)
{
	struct last_log *l = arg;
	pthread_mutex_lock(&l->mu);
	if (i < 2) {
		l->n[i]++;
		l->t[i] = t_ns;
	}
	pthread_mutex_unlock(&l->mu);
}

static void test_bracket(void)
{
	static const double exp_us[3] = {2000, 8000, 500};
	struct camera *c[2] = {NULL, NULL};
	struct vt_image dn[6] = {{0}}, first[6] = {{0}};
	struct trigger_log log;
	struct vt_err err = {{0}};
	struct pattern p;
	struct vt_image img = {0};
	struct simcam_capture cap;
	double e1, e2, moved = 0;

	memset(&log, 0, sizeof(log));
	if (!S.up) {
		CHECK(0);
		return;
	}
	for (int i = 0; i < 2; i++)
		CHECK_OK(cam_open("aravis", &S.rig.cam[i], i, 0, 2000, &c[i], &err));
	if (!c[0] || !c[1] || !c[0]->st.connected || !c[1]->st.connected) {
		CHECK(0);
		goto out;
	}
	struct last_log ll = { .mu = PTHREAD_MUTEX_INITIALIZER };
	for (int i = 0; i < 2; i++)
		cam_set_last_trigger_hook(c[i], on_last, &ll, (size_t)i);
	uint64_t t_before = mono_ns();
	CHECK_OK(cam_capture_bracket(c, 2, exp_us, 3, dn, 3, on_trigger, &log, &err));
	uint64_t t_after = mono_ns();
	for (int i = 0; i < 2; i++)
		cam_set_last_trigger_hook(c[i], NULL, NULL, 0);
	/* each camera's last trigger reported once; its frame opened after it, on the host's clock */
	CHECK(ll.n[0] == 1 && ll.n[1] == 1);
	for (int i = 0; i < 2; i++) {
		uint64_t t0 = c[i]->st.last_start_ns;
		CHECK(t0 >= t_before && t0 <= t_after);
		CHECK(ll.t[i] >= t_before && ll.t[i] <= t_after);
	}
	/* the hook runs once per exposure of camera 0, in shooting order */
	CHECK(log.n == 3 && log.calls[0] == 1 && log.calls[1] == 1 && log.calls[2] == 1);
	CHECK(log.order[0] == 0 && log.order[1] == 1 && log.order[2] == 2);
	CHECK(c[0]->st.frames == 3 && c[1]->st.frames == 3 && c[1]->exposure_us == 500);
	e1 = bracket_error(dn, 2, exp_us, 3);
	printf("  bracket of 3 on 2 cameras: largest DN difference to the renders %.2f\n", e1);
	CHECK(e1 <= 8.01);
	for (int k = 0; k < 6; k++) {
		CHECK_OK(img_alloc(&first[k], dn[k].width, dn[k].height, 3, &err));
		if (first[k].data && dn[k].data)
			memcpy(first[k].data, dn[k].data, img_count(&dn[k]) * sizeof(float));
	}
	/* another backdrop: the next bracket must see it, on every frame */
	CHECK_OK(pat_parse("sinusoid:wavelength=31:dir=0,1:phase=1:c0=0,0,0:c1=1,1,1", &p, &err));
	CHECK_OK(pat_render(&p, S.rig.mon[0].width_px, S.rig.mon[0].height_px, &img, &err));
	uint64_t before = 0;
	{
		struct vt_image tmp = {0};
		simcam_render(S.world, 0, simbd_now_ns(), 1, 1, &tmp, &cap, &err);
		img_free(&tmp);
	}
	before = cap.backdrop_frame[0];
	CHECK_OK(simbd_writer_publish(S.wr[0], &img, NULL, &err));
	img_free(&img);
	/* bounded wait for the new frame to light up (its latency is a fraction of a ms) */
	for (int k = 0; k < 500; k++) {
		struct vt_image tmp = {0};
		simcam_render(S.world, 0, simbd_now_ns(), 1, 1, &tmp, &cap, &err);
		img_free(&tmp);
		if (cap.backdrop_frame[0] != before)
			break;
		struct timespec ts = {0, 1000000};
		nanosleep(&ts, NULL);
	}
	CHECK(cap.backdrop_frame[0] != before);
	CHECK_OK(cam_capture_bracket(c, 2, exp_us, 3, dn, 3, NULL, NULL, &err));
	e2 = bracket_error(dn, 2, exp_us, 3);
	for (int k = 0; k < 6; k++)
		for (size_t q = 0; first[k].data && dn[k].data && q < img_count(&dn[k]); q++)
			moved = fmax(moved, fabs(dn[k].data[q] - first[k].data[q]));
	printf("  after a backdrop change: largest DN difference to the renders %.2f, to the "
	       "frames before %.1f\n", e2, moved);
	CHECK(e2 <= 8.01);
	CHECK(moved > 100);
	CHECK(log.n == 3); /* no hook given: none called */
out:
	for (int k = 0; k < 6; k++) {
		img_free(&dn[k]);
		img_free(&first[k]);
	}
	for (int i = 0; i < 2; i++)
		cam_close(c[i]);
}

static void test_demosaic(void)
{
	enum { w = 8, h = 6 };
	float raw[w * h], rgb[w * h * 3];
	double maxd = 0;

	/* a flat colour (R 10, G 20, B 30) in an RGGB mosaic comes back flat */
	for (size_t y = 0; y < h; y++)
		for (size_t x = 0; x < w; x++)
			raw[y * w + x] = (y % 2 == 0 && x % 2 == 0) ? 10 : (y % 2 && x % 2) ? 30 : 20;
	cam_demosaic_rggb(raw, w, h, rgb);
	for (size_t i = 0; i < w * h; i++)
		maxd = fmax(maxd, fabs(rgb[3 * i] - 10) + fabs(rgb[3 * i + 1] - 20) +
					  fabs(rgb[3 * i + 2] - 30));
	CHECK(maxd < 1e-6);
	/* a horizontal ramp in every channel is reproduced away from the border */
	for (size_t y = 0; y < h; y++)
		for (size_t x = 0; x < w; x++)
			raw[y * w + x] = (float)x;
	cam_demosaic_rggb(raw, w, h, rgb);
	maxd = 0;
	for (size_t y = 1; y + 1 < h; y++)
		for (size_t x = 1; x + 1 < w; x++)
			for (int c = 0; c < 3; c++)
				maxd = fmax(maxd, fabs(rgb[(y * w + x) * 3 + c] - (double)x));
	CHECK(maxd < 1e-6);
}

int main(int argc, char **argv)
{
	if (!getenv("VT_NETNS")) {
		char self[PATH_MAX];
		ssize_t n = readlink("/proc/self/exe", self, sizeof(self) - 1);
		if (n > 0) {
			self[n] = 0;
			char *args[] = {"sh", "tests/sim/netns.sh", self, NULL};
			pid_t pid = fork();
			if (pid == 0) {
				execv("/bin/sh", args);
				_exit(127);
			}
			int st = 0;
			if (pid > 0 && waitpid(pid, &st, 0) == pid && WIFEXITED(st)) {
				if (WEXITSTATUS(st) == 77) {
					check_init(argc, argv);
					printf("skip test_drivers_camera/all: no user+network namespaces\n");
					return 0;
				}
				return WEXITSTATUS(st);
			}
		}
		printf("FAIL test_drivers_camera/netns: could not run tests/sim/netns.sh\n");
		return 1;
	}
	check_init(argc, argv);
	vt_log_set_level(VT_LOG_ERROR);
	int rc = setup();
	RUN(test_demosaic);
	RUN(test_frame_matches_render);
	RUN(test_two_together_and_loss);
	RUN(test_vanish_reconnect);
	RUN(test_bracket);
	teardown();
	return rc ? 1 : check_done();
}
