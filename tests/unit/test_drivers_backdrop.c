/*
 * The backdrop drivers: the shm backend against scansim's panel side
 * (tests/sim/sim_backdrop.c) — pattern shown, latency honoured, header
 * mismatches named — and the DRM backend's hardware-independent parts
 * (XRGB8888 conversion, mode choice, a missing device named).
 */
#include <fcntl.h>
#include <math.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "drivers/backdrop_backend.h"
#include "tests/sim/sim_backdrop.h"
#include "tests/unit/check.h"

static void make_rig(struct rig *rig)
{
	memset(rig, 0, sizeof(*rig));
	rig->n_monitors = 2;
	for (int m = 0; m < 2; m++) {
		struct rig_monitor *mon = &rig->mon[m];
		snprintf(mon->name, sizeof(mon->name), "%s", m ? "bottom" : "back");
		mon->width_px = m ? 64 : 96;
		mon->height_px = m ? 64 : 54;
		mon->pitch_mm = 1;
		mon->max_radiance = 1;
		mon->refresh_hz = 60;
		mon->latency_frames = 2;
	}
}

static void test_shm_show(void)
{
	struct rig rig;
	struct simbd *panel[2] = {NULL, NULL};
	struct backdrop *bd = NULL;
	struct vt_err err = {{0}};
	char prefix[64], name[96];
	struct pattern sweep, sin;
	struct vt_image want = {0};
	int rc;

	make_rig(&rig);
	snprintf(prefix, sizeof(prefix), "/vt-test-bd-%d", (int)getpid());
	for (int m = 0; m < 2; m++) {
		snprintf(name, sizeof(name), "%s-%s", prefix, rig.mon[m].name);
		rc = simbd_create(name, &rig.mon[m], 0.5, &panel[m], &err);
		CHECK(rc == 0);
		if (rc) {
			printf("  %s\n", err.msg);
			goto out;
		}
	}
	snprintf(name, sizeof(name), "shm:%s", prefix);
	rc = bd_open(name, &rig, &bd, &err);
	CHECK(rc == 0);
	if (rc) {
		printf("  %s\n", err.msg);
		goto out;
	}
	/* latency from the header: 2 frames at 60 Hz, time-scaled by 0.5 */
	CHECK_NEAR((double)bd->latency_ns[0], 2 / 60.0 * 0.5 * 1e9, 1e5);
	CHECK_OK(pat_parse("sweep:dir=1,0:offset=40:sigma=5", &sweep, &err));
	CHECK_OK(pat_parse("sinusoid:wavelength=17:dir=0.6,0.8:phase=1:c0=0,0,0:c1=1,0.5,0.25",
			   &sin, &err));
	CHECK_OK(bd_show(bd, RIG_BACK, &sweep, &err));
	CHECK_OK(bd_show(bd, RIG_BOTTOM, &sin, &err));
	{
		/* within the latency the panel still shows black */
		uint64_t t_pub = bd->visible_at_ns[RIG_BACK] - bd->latency_ns[RIG_BACK] - 200000;
		struct simbd_snapshot *s = simbd_acquire(panel[RIG_BACK], t_pub + 1000);
		CHECK(s && s->frame == 0);
		simbd_release(panel[RIG_BACK], s);
	}
	uint64_t waited = bd_wait_visible(bd);
	CHECK(waited > 0);
	for (int m = 0; m < 2; m++) {
		struct simbd_snapshot *s = simbd_acquire(panel[m], simbd_now_ns());
		double maxd = 0;
		CHECK(s && s->frame == 1);
		if (!s)
			continue;
		CHECK_OK(pat_render(m ? &sin : &sweep, rig.mon[m].width_px, rig.mon[m].height_px,
				    &want, &err));
		for (size_t i = 0; i < img_count(&want); i++)
			maxd = fmax(maxd, fabs(want.data[i] - s->img.data[i]));
		CHECK(maxd < 1e-6);
		img_free(&want);
		simbd_release(panel[m], s);
	}
	/* the same pattern again is not republished */
	CHECK_OK(bd_show(bd, RIG_BACK, &sweep, &err));
	CHECK(bd->frames == 2);
	/* a new one is, and the panel follows after the latency */
	sweep.offset_px = 60;
	CHECK_OK(bd_show(bd, RIG_BACK, &sweep, &err));
	bd_wait_visible(bd);
	{
		struct simbd_snapshot *s = simbd_acquire(panel[RIG_BACK], simbd_now_ns());
		CHECK(s && s->frame == 2);
		/* stripe centre at u = 60: pixel 59 centre 59.5 is brightest */
		if (s)
			CHECK(s->img.data[(10 * 96 + 59) * 3] > s->img.data[(10 * 96 + 40) * 3]);
		simbd_release(panel[RIG_BACK], s);
	}
	/* a shot tag: the same pixels published again carrying it, the panel hands it on;
	 * the same tag again publishes nothing, tag 0 is a frame without one */
	{
		uint64_t h0 = 0;
		struct simbd_snapshot *s = simbd_acquire(panel[RIG_BACK], simbd_now_ns());
		CHECK(s && s->shot == 0);
		if (s)
			h0 = s->hash;
		simbd_release(panel[RIG_BACK], s);
		bd_set_shot(bd, 0x2a);
		CHECK_OK(bd_show(bd, RIG_BACK, &sweep, &err));
		bd_wait_visible(bd);
		CHECK(bd->frames == 4);
		s = simbd_acquire(panel[RIG_BACK], simbd_now_ns());
		CHECK(s && s->frame == 3 && s->shot == 0x2a && s->hash == h0);
		simbd_release(panel[RIG_BACK], s);
		bd_set_shot(bd, 0x2a);
		CHECK_OK(bd_show(bd, RIG_BACK, &sweep, &err));
		CHECK(bd->frames == 4);
		bd_set_shot(bd, 0);
		CHECK_OK(bd_show(bd, RIG_BACK, &sweep, &err));
		bd_wait_visible(bd);
		s = simbd_acquire(panel[RIG_BACK], simbd_now_ns());
		CHECK(s && s->frame == 4 && s->shot == 0);
		simbd_release(panel[RIG_BACK], s);
	}
	/* a writer killed mid-frame leaves the next slot's sequence lock odd: still shown */
	{
		char seg[96];
		int fd;
		snprintf(seg, sizeof(seg), "%s-back", prefix);
		fd = shm_open(seg, O_RDWR, 0);
		CHECK(fd >= 0);
		if (fd >= 0) {
			struct stat st;
			fstat(fd, &st);
			unsigned char *base = mmap(NULL, (size_t)st.st_size, PROT_READ | PROT_WRITE,
						   MAP_SHARED, fd, 0);
			close(fd);
			CHECK(base != MAP_FAILED);
			if (base != MAP_FAILED) {
				struct simbd_header h;
				uint64_t seq;
				memcpy(&h, base, sizeof(h));
				unsigned char *slot = base + h.header_bytes +
						      (size_t)((h.frame_counter + 1) % h.n_slots) * h.slot_bytes;
				memcpy(&seq, slot, 8);
				seq |= 1;
				memcpy(slot, &seq, 8);
				munmap(base, (size_t)st.st_size);
			}
		}
		sweep.offset_px = 20;
		CHECK_OK(bd_show(bd, RIG_BACK, &sweep, &err));
		bd_wait_visible(bd);
		struct simbd_snapshot *s = simbd_acquire(panel[RIG_BACK], simbd_now_ns());
		CHECK(s && s->frame == 5); /* after the shot-tag frames 3 and 4 */
		if (s)
			CHECK(s->img.data[(10 * 96 + 19) * 3] > s->img.data[(10 * 96 + 59) * 3]);
		simbd_release(panel[RIG_BACK], s);
	}
out:
	bd_close(bd);
	for (int m = 0; m < 2; m++)
		simbd_destroy(panel[m]);
}

/* The panel's frame and how far it is from pattern p rendered at the monitor's size. */
static double shown_diff_at(struct simbd *panel, const struct rig_monitor *mon,
			    const struct pattern *p, uint64_t t_ns, uint64_t *frame)
{
	struct simbd_snapshot *s = simbd_acquire(panel, t_ns);
	struct vt_image want = {0};
	struct vt_err err = {{0}};
	double maxd = 0;

	*frame = s ? s->frame : (uint64_t)-1;
	if (!s || pat_render(p, mon->width_px, mon->height_px, &want, &err)) {
		simbd_release(panel, s);
		return INFINITY;
	}
	for (size_t i = 0; i < img_count(&want); i++)
		maxd = fmax(maxd, fabs(want.data[i] - s->img.data[i]));
	img_free(&want);
	simbd_release(panel, s);
	return maxd;
}

static double shown_diff(struct simbd *panel, const struct rig_monitor *mon,
			 const struct pattern *p, uint64_t *frame)
{
	return shown_diff_at(panel, mon, p, simbd_now_ns(), frame);
}

/*
 * bd_prepare renders into the shm slot of the next frame: the panel keeps
 * showing the current frame meanwhile (the slot's lock is odd, the counter
 * unchanged), bd_show of that pattern publishes it exactly, and bd_show of
 * another pattern overwrites it instead.
 */
static void test_shm_prepare_in_place(void)
{
	struct rig rig;
	struct simbd *panel[2] = {NULL, NULL};
	struct backdrop *bd = NULL;
	struct vt_err err = {{0}};
	char prefix[64], name[96];
	struct pattern a, b, c;
	uint64_t f;

	make_rig(&rig);
	snprintf(prefix, sizeof(prefix), "/vt-test-bdp-%d", (int)getpid());
	for (int m = 0; m < 2; m++) {
		snprintf(name, sizeof(name), "%s-%s", prefix, rig.mon[m].name);
		CHECK_OK(simbd_create(name, &rig.mon[m], 0.1, &panel[m], &err));
	}
	snprintf(name, sizeof(name), "shm:%s", prefix);
	if (!panel[0] || !panel[1] || bd_open(name, &rig, &bd, &err)) {
		CHECK(!"backdrop opened");
		printf("  %s\n", err.msg);
		goto out;
	}
	CHECK_OK(pat_parse("sweep:dir=1,0:offset=30:sigma=4", &a, &err));
	CHECK_OK(pat_parse("sweep:dir=0,1:offset=20:sigma=3:c1=1,0.5,0.25", &b, &err));
	CHECK_OK(pat_parse("sinusoid:wavelength=11:dir=0.6,0.8:phase=0.3", &c, &err));
	CHECK_OK(bd_show(bd, RIG_BACK, &a, &err));
	bd_wait_visible(bd);
	CHECK(shown_diff(panel[RIG_BACK], &rig.mon[RIG_BACK], &a, &f) < 1e-6 && f == 1);
	/* prepared in place: nothing new on the panel, even a second later */
	CHECK_OK(bd_prepare(bd, RIG_BACK, &b, &err));
	CHECK(bd->next_in_place[RIG_BACK]);
	CHECK(bd->frames == 1);
	CHECK(shown_diff_at(panel[RIG_BACK], &rig.mon[RIG_BACK], &a, simbd_now_ns() + 1000000000ull,
			    &f) < 1e-6 && f == 1);
	/* shown: published as rendered */
	CHECK_OK(bd_show(bd, RIG_BACK, &b, &err));
	bd_wait_visible(bd);
	CHECK(bd->frames == 2 && !bd->have_next[RIG_BACK]);
	CHECK(shown_diff(panel[RIG_BACK], &rig.mon[RIG_BACK], &b, &f) < 1e-6 && f == 2);
	/* prepared, then another pattern shown: that one, whole */
	CHECK_OK(bd_prepare(bd, RIG_BACK, &a, &err));
	CHECK_OK(bd_show(bd, RIG_BACK, &c, &err));
	bd_wait_visible(bd);
	CHECK(!bd->have_next[RIG_BACK]);
	CHECK(shown_diff(panel[RIG_BACK], &rig.mon[RIG_BACK], &c, &f) < 1e-6 && f == 3);
	/* and the prepared one is rendered again when it comes */
	CHECK_OK(bd_show(bd, RIG_BACK, &a, &err));
	bd_wait_visible(bd);
	CHECK(shown_diff(panel[RIG_BACK], &rig.mon[RIG_BACK], &a, &f) < 1e-6 && f == 4);
	/* the other monitor never moved */
	CHECK(shown_diff(panel[RIG_BOTTOM], &rig.mon[RIG_BOTTOM], &a, &f) > 0 && f == 0);
out:
	bd_close(bd);
	for (int m = 0; m < 2; m++)
		simbd_destroy(panel[m]);
}

static void test_shm_mismatch(void)
{
	struct rig rig, other;
	struct simbd *panel[2] = {NULL, NULL};
	struct backdrop *bd = NULL;
	struct vt_err err = {{0}};
	char prefix[64], name[96];

	make_rig(&rig);
	snprintf(prefix, sizeof(prefix), "/vt-test-bdm-%d", (int)getpid());
	for (int m = 0; m < 2; m++) {
		snprintf(name, sizeof(name), "%s-%s", prefix, rig.mon[m].name);
		CHECK_OK(simbd_create(name, &rig.mon[m], 1, &panel[m], &err));
	}
	other = rig;
	other.mon[RIG_BOTTOM].width_px = 65;
	snprintf(name, sizeof(name), "shm:%s", prefix);
	CHECK(bd_open(name, &other, &bd, &err) == -VT_ECONFIG && !bd);
	CHECK(strstr(err.msg, "bottom") && strstr(err.msg, "65"));
	CHECK(bd_open("shm:/vt-test-no-such-segment", &rig, &bd, &err) == -VT_EMISSING);
	CHECK(strstr(err.msg, "/vt-test-no-such-segment-back") != NULL);
	CHECK(bd_open("hdmi:0", &rig, &bd, &err) == -VT_ECONFIG);
	for (int m = 0; m < 2; m++)
		simbd_destroy(panel[m]);
}

static void test_xrgb(void)
{
	float px[] = {0, 0, 0, 1, 1, 1, 2, -1, NAN, 0.5f, 0.0031308f, 0.2159f};
	uint32_t out[4];

	bd_rgb_to_xrgb8888(px, 4, out);
	CHECK(out[0] == 0x000000);
	CHECK(out[1] == 0xffffff);
	CHECK(out[2] == 0xff0000); /* clamped; negative and NaN are black */
	/* sRGB: 0.5 -> 188, 0.0031308 -> 10 (12.92 x 0.0031308 x 255), 0.2159 -> 128 */
	CHECK(out[3] >> 16 == 188);
	CHECK(((out[3] >> 8) & 0xff) == 10);
	CHECK((out[3] & 0xff) == 128);
}

static void test_mode_choice(void)
{
	struct bd_mode modes[] = {
		{1920, 1080, 60000, true}, {1280, 720, 60000, false},
		{1280, 720, 50000, false}, {1280, 720, 75000, false}, {800, 600, 60000, false},
	};
	CHECK(bd_choose_mode(modes, 5, 1280, 720) == 3);
	CHECK(bd_choose_mode(modes, 5, 1024, 768) == 0);
	CHECK(bd_choose_mode(modes + 1, 4, 1024, 768) == 0);
	CHECK(bd_choose_mode(modes, 0, 1280, 720) == -1);
}

static void test_drm_missing(void)
{
	struct rig rig;
	struct backdrop *bd = NULL;
	struct vt_err err = {{0}};

	make_rig(&rig);
	CHECK(bd_open("drm:/dev/dri/card-none", &rig, &bd, &err) < 0 && !bd);
	CHECK(strstr(err.msg, "/dev/dri/card-none") != NULL);
	/* not a KMS device */
	CHECK(bd_open("drm:/dev/null", &rig, &bd, &err) < 0 && !bd);
	CHECK(strstr(err.msg, "not a KMS device") != NULL);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_shm_show);
	RUN(test_shm_prepare_in_place);
	RUN(test_shm_mismatch);
	RUN(test_xrgb);
	RUN(test_mode_choice);
	RUN(test_drm_missing);
	return check_done();
}
