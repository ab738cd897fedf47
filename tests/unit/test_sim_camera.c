/*
 * The simulated GigE cameras through the real Aravis client, inside a private
 * network namespace (this binary re-executes itself under tests/sim/netns.sh):
 * all six found by serial; exposure, gain and pixel format set through the
 * camera's features; a software-triggered frame equals `scansim render` of the
 * same state (noise off: exactly) and the simulator's own render; noise on:
 * the same capture twice is bit-identical and differs from the noiseless one
 * only as the noise model allows; RGB8, BayerRG8 and Mono16; a trigger right
 * after a pattern change sees the old pattern, after the display latency the
 * new one; GVSP packet loss and a vanishing camera as Aravis sees them.
 * Tiny cameras (64x48) and few rays keep it fast.
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <limits.h>
#include <stdint.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>

#include <arv.h>

#include "lib/exrio.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/pattern.h"
#include "lib/rig.h"
#include "tests/sim/sim_calib.h"
#include "tests/sim/sim_camera.h"

#define W 64
#define H 48
#define SPP 4
#define RIG "etc/rig-sim.json"
#define SCENE "tests/sim/scenes/glass-sphere.json"
#define PAT_BACK "sinusoid:wavelength=97:dir=1,0:phase=0:c0=0,0,0:c1=1,1,1"
#define PAT_BACK2 "sinusoid:wavelength=61:dir=0,1:phase=1:c0=0,0,0:c1=1,1,1"
#define PAT_BOTTOM "white"

static struct {
	struct rig rig;
	struct scene *scene;
	char cache[256], tmp[256];
	struct simtt *tt;
	struct simbd *bd[2];
	struct simbd_writer *wr[2];
	struct simcam_world *world;
	struct simcam *cam[RIG_MAX_CAMERAS];
	char id[RIG_MAX_CAMERAS][128];
	uint64_t latency_ns;
	uint64_t pub_ns;
	uint64_t pop_timeout_us;        /* 0: 4 s */
	bool up;
} S;

static void sleep_until(uint64_t t)
{
	for (int i = 0; i < 10000 && mono_ns() < t; i++) {
		struct timespec ts = { 0, 2000000 };
		nanosleep(&ts, NULL);
	}
}

static int publish(int m, const char *spec)
{
	struct pattern p;
	struct vt_image img = { 0 };
	struct vt_err err = { "" };
	int rc = pat_parse(spec, &p, &err);
	if (!rc)
		rc = pat_render(&p, S.rig.mon[m].width_px, S.rig.mon[m].height_px, &img, &err);
	if (!rc)
		rc = simbd_writer_publish(S.wr[m], &img, NULL, &err);
	if (rc)
		printf("  publish %s: %s\n", spec, vt_err_msg(&err, rc));
	img_free(&img);
	if (m == RIG_BACK)
		S.pub_ns = mono_ns();
	return rc;
}

static uint64_t world_id(void)
{
	uint64_t h = 0x76697472696e65ull; /* as scansim does */
	tr_hash_file(RIG, &h, NULL);
	tr_hash_file(SCENE, &h, NULL);
	return h;
}

static int setup(void)
{
	struct vt_err err = { "" };
	int rc;

	if ((rc = rig_load(RIG, &S.rig, &err)) || (rc = scene_load(SCENE, &S.scene, &err)))
		goto fail;
	for (size_t i = 0; i < S.rig.n_cameras; i++)
		if ((rc = rig_camera_resize(&S.rig.cam[i], W, H, &err)))
			goto fail;
	/* a slow panel, so that "right after a change" has a wide margin on a loaded machine */
	for (size_t m = 0; m < S.rig.n_monitors; m++)
		S.rig.mon[m].latency_frames = 15; /* 250 ms */
	snprintf(S.tmp, sizeof(S.tmp), "%s", check_tmpdir());
	snprintf(S.cache, sizeof(S.cache), "%s/cache", S.tmp);
	mkdir(S.cache, 0700);
	struct simtt_opts to = { .name = "object", .rig = S.rig.object_tt, .time_scale = 1,
				 .seed = 1, .powerup_deg = 0 };
	to.rig.port = 0;
	if ((rc = simtt_start(&to, &S.tt, &err)))
		goto fail;
	for (size_t m = 0; m < S.rig.n_monitors; m++) {
		char name[64];
		snprintf(name, sizeof(name), "/vitrine-test%d-%s", (int)getpid(), S.rig.mon[m].name);
		if ((rc = simbd_create(name, &S.rig.mon[m], 1.0, &S.bd[m], &err)) ||
		    (rc = simbd_writer_open(name, S.rig.mon[m].width_px, S.rig.mon[m].height_px,
					    &S.wr[m], &err)))
			goto fail;
	}
	S.latency_ns = simbd_latency_ns(S.bd[0]);
	struct simcam_world_opts wo = { .rig = &S.rig, .scene = S.scene, .cache_dir = S.cache,
					.world_id = world_id(), .spp = SPP, .spp_edge = SPP,
					.trace_seed = 1, .n_arc = 1, .arc_deg = { 0 },
					.time_scale = 0.01, .noise = false, .noise_seed = 1,
					.object_tt = S.tt, .backdrop = { S.bd[0], S.bd[1] } };
	if ((rc = simcam_world_new(&wo, &S.world, &err)))
		goto fail;
	double zero = 0;
	if ((rc = simcam_world_precompute(S.world, &zero, 1, &err)))
		goto fail;
	for (size_t i = 0; i < S.rig.n_cameras; i++)
		if ((rc = simcam_start(S.world, (int)i, &S.cam[i], &err)))
			goto fail;
	if ((rc = publish(RIG_BACK, PAT_BACK)) || (rc = publish(RIG_BOTTOM, PAT_BOTTOM)))
		goto fail;
	sleep_until(S.pub_ns + S.latency_ns + 1000000);
	S.up = true;
	return 0;
fail:
	printf("  setup: %s\n", vt_err_msg(&err, rc));
	return rc;
}

static void teardown(void)
{
	for (size_t i = 0; i < RIG_MAX_CAMERAS; i++)
		simcam_stop(S.cam[i]);
	simcam_world_free(S.world);
	for (int m = 0; m < 2; m++) {
		simbd_writer_close(S.wr[m]);
		simbd_destroy(S.bd[m]);
	}
	simtt_stop(S.tt);
	scene_free(S.scene);
}

/* ---- the client side ---- */

struct client {
	ArvCamera *cam;
	ArvStream *stream;
	size_t payload;
};

static void client_close(struct client *c)
{
	if (c->cam && c->stream)
		arv_camera_stop_acquisition(c->cam, NULL);
	g_clear_object(&c->stream);
	g_clear_object(&c->cam);
}

static int client_open(struct client *c, const char *id, ArvPixelFormat pf, double exposure_us)
{
	GError *e = NULL;
	memset(c, 0, sizeof(*c));
	c->cam = arv_camera_new(id, &e);
	if (!c->cam)
		goto fail;
	arv_camera_set_pixel_format(c->cam, pf, &e);
	if (!e)
		arv_camera_set_exposure_time(c->cam, exposure_us, &e);
	if (!e)
		arv_camera_set_gain(c->cam, 0, &e);
	if (!e)
		arv_camera_set_acquisition_mode(c->cam, ARV_ACQUISITION_MODE_CONTINUOUS, &e);
	if (!e)
		arv_camera_set_trigger(c->cam, "Software", &e);
	if (e)
		goto fail;
	c->payload = (size_t)arv_camera_get_payload(c->cam, &e);
	if (e)
		goto fail;
	c->stream = arv_camera_create_stream(c->cam, NULL, NULL, &e);
	if (!c->stream)
		goto fail;
	for (int i = 0; i < 3; i++)
		arv_stream_push_buffer(c->stream, arv_buffer_new(c->payload, NULL));
	arv_camera_start_acquisition(c->cam, &e);
	if (e)
		goto fail;
	return 0;
fail:
	printf("  aravis %s: %s\n", id, e ? e->message : "failed");
	g_clear_error(&e);
	client_close(c);
	return -1;
}

/* Trigger and wait for one frame; copies its bytes into out (size bytes). Returns the status. */
static int grab(struct client *c, uint8_t *out, size_t size, uint64_t *t_trigger)
{
	GError *e = NULL;
	if (t_trigger)
		*t_trigger = mono_ns();
	arv_camera_software_trigger(c->cam, &e);
	if (e) {
		g_clear_error(&e);
		return -1;
	}
	ArvBuffer *b = arv_stream_timeout_pop_buffer(c->stream, S.pop_timeout_us ? S.pop_timeout_us :
								    4000000);
	if (!b)
		return -2;
	int st = arv_buffer_get_status(b);
	size_t n = 0;
	const void *d = arv_buffer_get_data(b, &n);
	if (st == ARV_BUFFER_STATUS_SUCCESS && d && n >= size)
		memcpy(out, d, size);
	arv_stream_push_buffer(c->stream, b);
	return st;
}

/* grab, and the frame's timestamp (the exposure's opening, CLOCK_MONOTONIC ns) */
static int grab_ts(struct client *c, uint8_t *out, size_t size, uint64_t *ts)
{
	GError *e = NULL;
	arv_camera_software_trigger(c->cam, &e);
	if (e) {
		g_clear_error(&e);
		return -1;
	}
	ArvBuffer *b = arv_stream_timeout_pop_buffer(c->stream, 4000000);
	if (!b)
		return -2;
	int st = arv_buffer_get_status(b);
	size_t n = 0;
	const void *d = arv_buffer_get_data(b, &n);
	if (st == ARV_BUFFER_STATUS_SUCCESS && d && n >= size)
		memcpy(out, d, size);
	*ts = mono_from_realtime_ns(arv_buffer_get_timestamp(b)); /* the camera's wall clock */
	arv_stream_push_buffer(c->stream, b);
	return st;
}

/* The expected bytes: the simulator's render now, packed like the camera does. */
static long expected(int cam, double exposure_ms, uint32_t pf, uint64_t t, uint8_t *out, size_t size,
		     struct vt_image *dn_out)
{
	struct vt_image dn = { 0 };
	struct vt_err err = { "" };
	int rc = simcam_render(S.world, cam, t, exposure_ms, 1.0, &dn, NULL, &err);
	if (rc) {
		printf("  render: %s\n", err.msg);
		return rc;
	}
	long n = simcam_pack(&dn, S.rig.cam[cam].bits, pf, 0, 0, W, H, out, size);
	if (dn_out)
		*dn_out = dn;
	else
		img_free(&dn);
	return n;
}

static void test_discovery(void)
{
	if (!S.up)
		{ SKIP("no simulator"); return; }
	arv_update_device_list();
	unsigned n = arv_get_n_devices();
	int found = 0;
	for (size_t i = 0; i < S.rig.n_cameras; i++)
		for (unsigned k = 0; k < n; k++) {
			const char *sn = arv_get_device_serial_nbr(k);
			if (sn && !strcmp(sn, S.rig.cam[i].serial)) {
				snprintf(S.id[i], sizeof(S.id[i]), "%s", arv_get_device_id(k));
				CHECK(!strcmp(arv_get_device_address(k), S.rig.cam[i].address));
				found++;
				break;
			}
		}
	CHECK(found == (int)S.rig.n_cameras);
	CHECK(S.rig.n_cameras == 6);
}

static void test_frame_equals_render(void)
{
	static uint8_t got[W * H * 3], want[W * H * 3];
	struct client c;
	if (!S.up || !S.id[0][0])
		{ SKIP("no camera"); return; }
	if (client_open(&c, S.id[0], ARV_PIXEL_FORMAT_RGB_8_PACKED, 20000)) {
		CHECK(0);
		return;
	}
	CHECK(c.payload == W * H * 3);
	uint64_t t;
	CHECK(grab(&c, got, sizeof(got), &t) == ARV_BUFFER_STATUS_SUCCESS);
	struct vt_image dn = { 0 };
	CHECK(expected(0, 20.0, SIMCAM_PF_RGB8, mono_ns(), want, sizeof(want), &dn) == W * H * 3);
	CHECK(memcmp(got, want, sizeof(got)) == 0);
	long sum = 0;
	for (size_t i = 0; i < sizeof(got); i++)
		sum += got[i];
	CHECK(sum > 0); /* the backdrop lights the frame: not a black frame that matches trivially */

	/* the same state through the scansim binary */
	char cmd[2048], out[320];
	snprintf(out, sizeof(out), "%s/render.exr", S.tmp);
	snprintf(cmd, sizeof(cmd),
		 "%s/bin/scansim render --rig %s --scene %s --camera 0 --turntable-deg 0 "
		 "--pattern '%s' --pattern-bottom '%s' --exposure-ms 20 --size %dx%d --spp %d "
		 "--spp-edge %d --cache %s --out %s 2>/dev/null",
		 getenv("BUILD") ? getenv("BUILD") : "build", RIG, "glass-sphere", PAT_BACK,
		 PAT_BOTTOM, W, H, SPP, SPP, S.cache, out);
	char bin[512];
	snprintf(bin, sizeof(bin), "%s/bin/scansim", getenv("BUILD") ? getenv("BUILD") : "build");
	if (access(bin, X_OK) == 0) {
		int st = system(cmd);
		CHECK(st == 0);
		struct vt_image r = { 0 };
		static const char *const rgb[] = { "R", "G", "B" };
		struct vt_err err = { "" };
		int rc = exrio_read(out, rgb, 3, &r, &err);
		CHECK_OK(rc);
		if (!rc) {
			CHECK(r.width == W && r.height == H);
			size_t diff = 0;
			for (size_t i = 0; i < W * H * 3 && r.width == W; i++)
				diff += r.data[i] != dn.data[i];
			CHECK(diff == 0);
			uint8_t packed[W * H * 3];
			CHECK(simcam_pack(&r, S.rig.cam[0].bits, SIMCAM_PF_RGB8, 0, 0, W, H, packed,
					  sizeof(packed)) == W * H * 3);
			CHECK(memcmp(packed, got, sizeof(got)) == 0);
		}
		img_free(&r);
	} else {
		printf("  (no %s: compared with the simulator's own render only)\n", bin);
	}
	img_free(&dn);

	/* a longer exposure is brighter */
	static uint8_t got2[W * H * 3];
	GError *e = NULL;
	arv_camera_set_exposure_time(c.cam, 40000, &e);
	CHECK(e == NULL);
	g_clear_error(&e);
	CHECK(grab(&c, got2, sizeof(got2), NULL) == ARV_BUFFER_STATUS_SUCCESS);
	CHECK(expected(0, 40.0, SIMCAM_PF_RGB8, mono_ns(), want, sizeof(want), NULL) == W * H * 3);
	CHECK(memcmp(got2, want, sizeof(got2)) == 0);
	long sum2 = 0;
	for (size_t i = 0; i < sizeof(got2); i++)
		sum2 += got2[i];
	CHECK(sum2 > sum);
	client_close(&c);
}

static void test_noise(void)
{
	static uint8_t a[W * H * 3], b[W * H * 3], clean[W * H * 3];
	struct client c;
	if (!S.up || !S.id[1][0])
		{ SKIP("no camera"); return; }
	if (client_open(&c, S.id[1], ARV_PIXEL_FORMAT_RGB_8_PACKED, 20000)) {
		CHECK(0);
		return;
	}
	simcam_world_set_noise(S.world, true);
	CHECK(grab(&c, a, sizeof(a), NULL) == ARV_BUFFER_STATUS_SUCCESS);
	CHECK(grab(&c, b, sizeof(b), NULL) == ARV_BUFFER_STATUS_SUCCESS);
	simcam_world_set_noise(S.world, false);
	CHECK(memcmp(a, b, sizeof(a)) == 0); /* the same capture: bit-identical */
	CHECK(expected(1, 20.0, SIMCAM_PF_RGB8, mono_ns(), clean, sizeof(clean), NULL) == W * H * 3);
	/* noise: mostly within a few 8-bit steps of the clean frame, not zero everywhere */
	size_t differ = 0, far = 0;
	double bias = 0;
	for (size_t i = 0; i < sizeof(a); i++) {
		int d = (int)a[i] - (int)clean[i];
		differ += d != 0;
		far += abs(d) > 6;
		bias += d;
	}
	bias /= (double)sizeof(a);
	CHECK(differ > sizeof(a) / 20);
	CHECK(far < sizeof(a) / 100);
	CHECK(fabs(bias) < 0.5);
	client_close(&c);
}

/*
 * The empty turntable (the world the alpha references are shot in) draws its
 * own noise: where the object hides nothing, the reference and the capture see
 * the same radiance, and the same draws would cancel in C - B. Each world stays
 * deterministic (resume compares spools byte for byte).
 */
static void test_noise_empty_turntable(void)
{
	struct simcam_world *e = NULL;
	struct vt_image obj0 = { 0 }, emp0 = { 0 }, obj = { 0 }, emp = { 0 }, emp2 = { 0 };
	struct simcam_capture co, ce;
	struct vt_err err = { "" };
	if (!S.up)
		{ SKIP("no world"); return; }
	struct simcam_world_opts wo = { .rig = &S.rig, .scene = S.scene, .empty = true,
					.cache_dir = S.cache, .world_id = world_id() ^ 0xe,
					.spp = SPP, .spp_edge = SPP, .trace_seed = 1, .n_arc = 1,
					.arc_deg = { 0 }, .time_scale = 0.01, .noise = false,
					.noise_seed = 1, .object_tt = S.tt,
					.backdrop = { S.bd[0], S.bd[1] } };
	CHECK_OK(simcam_world_new(&wo, &e, &err));
	if (!e)
		return;
	uint64_t t = mono_ns();
	int cam = 0;
	CHECK_OK(simcam_render(S.world, cam, t, 20.0, 1.0, &obj0, NULL, &err));
	CHECK_OK(simcam_render(e, cam, t, 20.0, 1.0, &emp0, NULL, &err));
	simcam_world_set_noise(S.world, true);
	simcam_world_set_noise(e, true);
	CHECK_OK(simcam_render(S.world, cam, t, 20.0, 1.0, &obj, &co, &err));
	CHECK_OK(simcam_render(e, cam, t, 20.0, 1.0, &emp, &ce, &err));
	CHECK_OK(simcam_render(e, cam, t, 20.0, 1.0, &emp2, NULL, &err));
	simcam_world_set_noise(S.world, false);
	if (obj.data && emp.data && emp2.data && obj0.data && emp0.data) {
		/* noise residuals (noisy - noiseless) of the two worlds over the unsaturated
		 * samples both see: the same draws correlate them almost fully */
		size_t n = obj.width * obj.height * 3, used = 0;
		float sat = (float)((1u << S.rig.cam[cam].bits) - 1);
		double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
		for (size_t i = 0; i < n; i++) {
			if (!(obj0.data[i] > 16 && emp0.data[i] > 16 && obj0.data[i] < sat - 16 &&
			      emp0.data[i] < sat - 16))
				continue;
			double a = obj.data[i] - obj0.data[i], b = emp.data[i] - emp0.data[i];
			sa += a, sb += b, saa += a * a, sbb += b * b, sab += a * b;
			used++;
		}
		CHECK(used > n / 10);
		double m = used ? (double)used : 1, va = saa / m - sa * sa / (m * m),
		       vb = sbb / m - sb * sb / (m * m), cab = sab / m - sa * sb / (m * m);
		double corr = va > 0 && vb > 0 ? cab / sqrt(va * vb) : 1;
		/* independent draws: |corr| ~ 1/sqrt(used), a few hundredths */
		CHECK(fabs(corr) < 0.15);
		if (!(fabs(corr) < 0.15))
			printf("  noise of the capture and the reference correlate: %.3f over %zu samples\n",
			       corr, used);
		CHECK(co.seed != ce.seed);
		CHECK(memcmp(emp.data, emp2.data, n * sizeof(float)) == 0); /* deterministic */
	}
	img_free(&obj0);
	img_free(&emp0);
	img_free(&obj);
	img_free(&emp);
	img_free(&emp2);
	simcam_world_free(e);
}

/*
 * The transports traced in another scene (the mirror ball of a calibration
 * plan): its frames differ from the empty rig's, the empty rig's come back the
 * same bytes, and the same ball shown again gives the same frames (its
 * transports kept, its noise seeded by its name).
 */
static void test_transport_scene(void)
{
	struct simcam_world *e = NULL;
	struct vt_image a = { 0 }, b = { 0 }, a2 = { 0 }, b2 = { 0 };
	struct simcam_capture ca, cb, cb2;
	struct scene *ball = NULL, *again = NULL;
	struct vt_err err = { "" };
	if (!S.up)
		{ SKIP("no world"); return; }
	struct simcam_world_opts wo = { .rig = &S.rig, .empty = true, .cache_dir = S.cache,
					.world_id = world_id() ^ 0xba, .spp = SPP, .spp_edge = SPP,
					.trace_seed = 1, .n_arc = 1, .arc_deg = { 0 },
					.time_scale = 0.01, .noise = true, .noise_seed = 1,
					.object_tt = S.tt, .backdrop = { S.bd[0], S.bd[1] } };
	CHECK_OK(simcam_world_new(&wo, &e, &err));
	CHECK_OK(simcal_ball_scene(v3(0, 0, 60), 60, 0.9, &ball, &err));
	CHECK_OK(simcal_ball_scene(v3(0, 0, 60), 60, 0.9, &again, &err));
	if (!e || !ball || !again) {
		simcam_world_free(e);
		scene_free(ball);
		scene_free(again);
		return;
	}
	uint64_t t = mono_ns();
	CHECK_OK(simcam_render(e, 0, t, 20.0, 1.0, &a, &ca, &err));
	CHECK_OK(simcam_world_set_transport_scene(e, ball, 77, "ball:0:0:60:60", &err));
	CHECK_OK(simcam_render(e, 0, t, 20.0, 1.0, &b, &cb, &err));
	CHECK_OK(simcam_world_set_transport_scene(e, NULL, 0, NULL, &err));
	CHECK_OK(simcam_render(e, 0, t, 20.0, 1.0, &a2, NULL, &err));
	CHECK_OK(simcam_world_set_transport_scene(e, again, 77, "ball:0:0:60:60", &err));
	CHECK_OK(simcam_render(e, 0, t, 20.0, 1.0, &b2, &cb2, &err));
	if (a.data && b.data && a2.data && b2.data) {
		size_t n = a.width * a.height * 3, differ = 0;
		for (size_t i = 0; i < n; i++)
			differ += fabsf(a.data[i] - b.data[i]) > 64;
		CHECK(differ > n / 50); /* the ball in view */
		CHECK(memcmp(a.data, a2.data, n * sizeof(float)) == 0);
		CHECK(memcmp(b.data, b2.data, n * sizeof(float)) == 0);
		CHECK(ca.seed != cb.seed && cb.seed == cb2.seed);
		printf("  the ball changes %zu of %zu samples; the empty rig and the ball again: same bytes\n",
		       differ, n);
	}
	CHECK(simcam_world_set_transport_scene(e, NULL, 0, NULL, &err) == 0);
	img_free(&a);
	img_free(&b);
	img_free(&a2);
	img_free(&b2);
	simcam_world_free(e);
}

static void test_pixel_formats(void)
{
	static uint8_t got[W * H * 2], want[W * H * 2];
	struct { ArvPixelFormat arv; uint32_t pf; size_t bpp; } f[] = {
		{ ARV_PIXEL_FORMAT_BAYER_RG_8, SIMCAM_PF_BAYERRG8, 1 },
		{ ARV_PIXEL_FORMAT_MONO_16, SIMCAM_PF_MONO16, 2 },
	};
	if (!S.up || !S.id[2][0])
		{ SKIP("no camera"); return; }
	for (size_t k = 0; k < 2; k++) {
		struct client c;
		if (client_open(&c, S.id[2], f[k].arv, 15000)) {
			CHECK(0);
			continue;
		}
		CHECK(c.payload == W * H * f[k].bpp);
		size_t n = W * H * f[k].bpp;
		CHECK(grab(&c, got, n, NULL) == ARV_BUFFER_STATUS_SUCCESS);
		CHECK(expected(2, 15.0, f[k].pf, mono_ns(), want, sizeof(want), NULL) == (long)n);
		CHECK(memcmp(got, want, n) == 0);
		client_close(&c);
	}
}

static void test_all_six(void)
{
	static uint8_t got[W * H * 3], want[W * H * 3];
	struct client c[6];
	int open_ok = 0;
	if (!S.up)
		{ SKIP("no simulator"); return; }
	for (int i = 0; i < 6; i++)
		open_ok += S.id[i][0] && client_open(&c[i], S.id[i], ARV_PIXEL_FORMAT_RGB_8_PACKED,
						     10000) == 0;
	CHECK(open_ok == 6);
	if (open_ok != 6)
		return;
	for (int i = 0; i < 6; i++) {
		CHECK(grab(&c[i], got, sizeof(got), NULL) == ARV_BUFFER_STATUS_SUCCESS);
		CHECK(expected(i, 10.0, SIMCAM_PF_RGB8, mono_ns(), want, sizeof(want), NULL) ==
		      W * H * 3);
		CHECK(memcmp(got, want, sizeof(got)) == 0);
	}
	for (int i = 0; i < 6; i++)
		client_close(&c[i]);
}

static void test_display_latency(void)
{
	static uint8_t got[W * H * 3], old_p[W * H * 3], new_p[W * H * 3];
	struct client c;
	if (!S.up || !S.id[0][0])
		{ SKIP("no camera"); return; }
	if (client_open(&c, S.id[0], ARV_PIXEL_FORMAT_RGB_8_PACKED, 20000)) {
		CHECK(0);
		return;
	}
	uint64_t t_old = mono_ns();
	CHECK(expected(0, 20.0, SIMCAM_PF_RGB8, t_old, old_p, sizeof(old_p), NULL) == W * H * 3);
	CHECK_OK(publish(RIG_BACK, PAT_BACK2));
	uint64_t t_pub = S.pub_ns, t_trig;
	CHECK(grab(&c, got, sizeof(got), &t_trig) == ARV_BUFFER_STATUS_SUCCESS);
	if (t_trig < t_pub + S.latency_ns / 2) /* otherwise the machine was too slow to tell */
		CHECK(memcmp(got, old_p, sizeof(got)) == 0);
	else
		printf("  trigger came %.0f ms after the change: early case not checked\n",
		       (double)(t_trig - t_pub) / 1e6);
	sleep_until(t_pub + S.latency_ns + 2000000);
	CHECK(grab(&c, got, sizeof(got), NULL) == ARV_BUFFER_STATUS_SUCCESS);
	CHECK(expected(0, 20.0, SIMCAM_PF_RGB8, mono_ns(), new_p, sizeof(new_p), NULL) == W * H * 3);
	CHECK(memcmp(got, new_p, sizeof(got)) == 0);
	CHECK(memcmp(new_p, old_p, sizeof(got)) != 0);
	client_close(&c);
}

/*
 * A pattern that lights up while the sensor is exposing shows in the frame as
 * the time-weighted mix of the two (what a rig that publishes the next pattern
 * too early gets): the frame equals the render of its exposure window, and
 * differs from either pattern alone.
 */
static void test_exposure_window(void)
{
	static uint8_t got[W * H * 3], want[W * H * 3], old_p[W * H * 3], new_p[W * H * 3];
	struct client c;
	if (!S.up || !S.id[0][0])
		{ SKIP("no camera"); return; }
	/* 10 s at the world's time scale 0.01: a 100 ms window; the panel's latency is 250 ms */
	const double exp_us = 10e6;
	uint64_t win = (uint64_t)(exp_us * 1000 * 0.01);
	if (client_open(&c, S.id[0], ARV_PIXEL_FORMAT_RGB_8_PACKED, exp_us)) {
		CHECK(0);
		return;
	}
	/* dim patterns: a 10 s exposure of the usual ones saturates */
	CHECK_OK(publish(RIG_BACK, "sinusoid:wavelength=97:dir=1,0:phase=0:c0=0,0,0:c1=.002,.002,.002"));
	sleep_until(S.pub_ns + S.latency_ns + 1000000);
	CHECK_OK(publish(RIG_BACK, "sinusoid:wavelength=31:dir=0,1:phase=2:c0=0,0,0:c1=.002,.002,.002"));
	uint64_t lit = S.pub_ns + S.latency_ns, ts = 0;
	/* frames back to back from the change until one straddles it (a trigger's delay varies) */
	for (int k = 0; k < 8; k++) {
		uint64_t t_trig = mono_ns();
		CHECK(grab_ts(&c, got, sizeof(got), &ts) == ARV_BUFFER_STATUS_SUCCESS);
		if (k == 0)
			printf("  trigger to exposure: %.2f ms\n", ((double)ts - (double)t_trig) / 1e6);
		if (!ts || ts + win > lit)
			break;
	}
	if (ts && ts < lit && ts + win > lit) {
		/*
		 * The frame is the window opening at its stamp. The stamp crosses the
		 * wall clock twice (camera and client each convert it to the monotonic
		 * clock, lib/monoclock.h), which a loaded machine can skew by a little:
		 * the frame must be the window opening within 2 ms of its stamp, and
		 * the exact window is tried first.
		 */
		int64_t shift = INT64_MAX;
		for (int k = 0; k <= 40 && shift == INT64_MAX; k++) {
			int64_t d = (int64_t)((k + 1) / 2) * 100000 * (k % 2 ? 1 : -1);
			struct vt_image dn = { 0 };
			struct vt_err err = { "" };
			uint64_t t0 = (uint64_t)((int64_t)ts + d);
			CHECK_OK(simcam_render_window(S.world, 0, t0, t0 + win, exp_us / 1000, 1.0, &dn,
						      NULL, &err));
			CHECK(simcam_pack(&dn, S.rig.cam[0].bits, SIMCAM_PF_RGB8, 0, 0, W, H, want,
					  sizeof(want)) == W * H * 3);
			img_free(&dn);
			/* within one code: the window's shares are exact to the ns of the stamp, and the
			 * two conversions of the stamp (camera, client) agree only to a few us (more
			 * under the sanitizers), so a rounding edge may fall either side */
			int off = 0;
			for (size_t i = 0; i < sizeof(got) && off <= 1; i++)
				off = abs((int)got[i] - (int)want[i]) > off ? abs((int)got[i] - (int)want[i]) : off;
			if (off <= 1)
				shift = d;
		}
		CHECK(shift != INT64_MAX);
		if (shift == INT64_MAX)
			printf("  no window opening within 2 ms of the frame's stamp renders the frame (stamp %.3f ms "
			       "after the change was published; the change lit %.3f ms after the stamp)\n",
			       ((double)ts - (double)S.pub_ns) / 1e6, ((double)lit - (double)ts) / 1e6);
		else if (shift)
			printf("  the frame is the window %.1f ms from its stamp\n", (double)shift / 1e6);
		CHECK(expected(0, exp_us / 1000, SIMCAM_PF_RGB8, ts, old_p, sizeof(old_p), NULL) ==
		      W * H * 3);
		CHECK(expected(0, exp_us / 1000, SIMCAM_PF_RGB8, ts + win, new_p, sizeof(new_p),
			       NULL) == W * H * 3);
		CHECK(memcmp(got, old_p, sizeof(got)) != 0);
		CHECK(memcmp(got, new_p, sizeof(got)) != 0);
		/* between the two, pixel by pixel (one code of rounding) */
		int outside = 0;
		for (size_t i = 0; i < sizeof(got); i++) {
			int lo = old_p[i] < new_p[i] ? old_p[i] : new_p[i];
			int hi = old_p[i] < new_p[i] ? new_p[i] : old_p[i];
			outside += got[i] + 1 < lo || got[i] > hi + 1;
		}
		CHECK(outside == 0);
	} else {
		printf("  exposure opened %.0f ms from the change: mixed case not checked\n",
		       ((double)ts - (double)lit) / 1e6);
	}
	client_close(&c);
}

static void test_packet_loss(void)
{
	static uint8_t got[W * H * 3];
	struct client c;
	if (!S.up || !S.id[3][0])
		{ SKIP("no camera"); return; }
	if (client_open(&c, S.id[3], ARV_PIXEL_FORMAT_RGB_8_PACKED, 10000)) {
		CHECK(0);
		return;
	}
	CHECK(grab(&c, got, sizeof(got), NULL) == ARV_BUFFER_STATUS_SUCCESS);
	simcam_fault_loss(S.cam[3], 0.3);
	int bad = 0;
	for (int i = 0; i < 3; i++)
		bad += grab(&c, got, sizeof(got), NULL) != ARV_BUFFER_STATUS_SUCCESS;
	CHECK(bad >= 1);
	simcam_fault_loss(S.cam[3], 0);
	/* frames of the lossy period may still drain; a clean one arrives within a few */
	int ok = 0;
	for (int i = 0; i < 5 && !ok; i++)
		ok = grab(&c, got, sizeof(got), NULL) == ARV_BUFFER_STATUS_SUCCESS;
	CHECK(ok);
	/* whole frames lost, deterministically: the next two never arrive, the third does */
	simcam_fault_drop_frames(S.cam[3], 2);
	S.pop_timeout_us = 500000;
	CHECK(grab(&c, got, sizeof(got), NULL) == -2);
	CHECK(grab(&c, got, sizeof(got), NULL) == -2);
	S.pop_timeout_us = 0;
	CHECK(grab(&c, got, sizeof(got), NULL) == ARV_BUFFER_STATUS_SUCCESS);
	client_close(&c);
}

static void test_vanish(void)
{
	static uint8_t got[W * H * 3];
	struct client c, c2;
	GError *e = NULL;
	if (!S.up || !S.id[4][0]) {
		SKIP("no camera");
		return;
	}
	CHECK(client_open(&c, S.id[4], ARV_PIXEL_FORMAT_RGB_8_PACKED, 10000) == 0);
	if (!c.cam)
		return;
	CHECK(grab(&c, got, sizeof(got), NULL) == ARV_BUFFER_STATUS_SUCCESS);
	CHECK_OK(simcam_fault_vanish(S.cam[4], 60)); /* brought back below */
	CHECK(!simcam_present(S.cam[4]));
	/* the open client's requests time out, a trigger brings no frame */
	guint32 v = 0;
	uint64_t t0 = mono_ns();
	arv_device_read_register(arv_camera_get_device(c.cam), 0x1f0 /* test register */, &v, &e);
	CHECK(e != NULL);
	g_clear_error(&e);
	(void)t0;
	arv_update_device_list();
	bool listed = false;
	for (unsigned k = 0; k < arv_get_n_devices(); k++)
		listed |= !strcmp(arv_get_device_serial_nbr(k), S.rig.cam[4].serial);
	CHECK(!listed);
	CHECK_OK(simcam_fault_vanish(S.cam[4], 0));
	CHECK(simcam_present(S.cam[4]));
	/* a timed absence ends by itself */
	CHECK_OK(simcam_fault_vanish(S.cam[4], 0.2));
	CHECK(!simcam_present(S.cam[4]));
	for (int i = 0; i < 300 && !simcam_present(S.cam[4]); i++) {
		struct timespec ts = { 0, 10000000 };
		nanosleep(&ts, NULL);
	}
	CHECK(simcam_present(S.cam[4]));
	client_close(&c);
	/* back in its power-up state: a new connection works */
	arv_update_device_list();
	CHECK(client_open(&c2, S.id[4], ARV_PIXEL_FORMAT_RGB_8_PACKED, 10000) == 0);
	if (c2.cam) {
		CHECK(grab(&c2, got, sizeof(got), NULL) == ARV_BUFFER_STATUS_SUCCESS);
		client_close(&c2);
	}
}

int main(int argc, char **argv)
{
	if (!getenv("VT_NETNS")) {
		char self[PATH_MAX];
		ssize_t n = readlink("/proc/self/exe", self, sizeof(self) - 1);
		if (n > 0) {
			self[n] = 0;
			char *args[] = { "sh", "tests/sim/netns.sh", self, NULL };
			pid_t pid = fork();
			if (pid == 0) {
				execv("/bin/sh", args);
				_exit(127);
			}
			int st = 0;
			if (pid > 0 && waitpid(pid, &st, 0) == pid && WIFEXITED(st)) {
				if (WEXITSTATUS(st) == 77) {
					check_init(argc, argv);
					printf("skip test_sim_camera/all: no user+network namespaces here\n");
					return 0;
				}
				return WEXITSTATUS(st);
			}
		}
		printf("FAIL test_sim_camera/netns: could not run tests/sim/netns.sh\n");
		return 1;
	}
	check_init(argc, argv);
	vt_log_set_level(VT_LOG_WARN);
	int rc = setup();
	if (rc)
		printf("FAIL test_sim_camera/setup\n");
	RUN(test_discovery);
	RUN(test_frame_equals_render);
	RUN(test_noise);
	RUN(test_noise_empty_turntable);
	RUN(test_transport_scene);
	RUN(test_pixel_formats);
	RUN(test_all_six);
	RUN(test_display_latency);
	RUN(test_exposure_window);
	RUN(test_packet_loss);
	RUN(test_vanish);
	teardown();
	return rc ? 1 : check_done();
}
