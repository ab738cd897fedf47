/*
 * The backdrop framebuffer: the layout of drivers/backdrop-shm.md (checked
 * with raw byte offsets, not the simulator's structs), display latency,
 * the ring, the frozen fault, and that the segment is gone after destroy.
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdint.h>
#include <sys/mman.h>
#include <sys/stat.h>

#include "tests/sim/sim_backdrop.h"

static struct rig_monitor mon(void)
{
	struct rig_monitor m = { 0 };
	snprintf(m.name, sizeof(m.name), "back");
	m.width_px = 16;
	m.height_px = 8;
	m.refresh_hz = 60;
	m.latency_frames = 2;
	return m;
}

static void shm_name(char *buf, size_t n, const char *what)
{
	snprintf(buf, n, "/vitrine-test%d-%s", (int)getpid(), what);
}

static uint32_t u32_at(const uint8_t *p, size_t off)
{
	uint32_t v;
	memcpy(&v, p + off, 4);
	return v;
}

static uint64_t u64_at(const uint8_t *p, size_t off)
{
	uint64_t v;
	memcpy(&v, p + off, 8);
	return v;
}

/* Publish exactly as the document says, with raw offsets. Returns publish_ns. */
static int64_t raw_publish(uint8_t *map, float value)
{
	uint32_t w = u32_at(map, 16), h = u32_at(map, 20), slot_bytes = u32_at(map, 36);
	uint32_t n_slots = u32_at(map, 32), hdr = u32_at(map, 12);
	uint64_t *fc = (uint64_t *)(map + 40);
	uint64_t f = __atomic_load_n(fc, __ATOMIC_ACQUIRE) + 1;
	uint8_t *slot = map + hdr + (f % n_slots) * slot_bytes;
	uint64_t *seq = (uint64_t *)slot;
	__atomic_store_n(seq, *seq + 1, __ATOMIC_RELAXED);
	__atomic_thread_fence(__ATOMIC_RELEASE);
	float *px = (float *)(slot + 64);
	for (size_t i = 0; i < (size_t)w * h * 3; i++)
		px[i] = value;
	px[3 * (1 * w + 2) + 1] = value * 0.5f; /* (u=2, v=1) green */
	memcpy(slot + 8, &f, 8);
	int64_t t = (int64_t)simbd_now_ns();
	memcpy(slot + 16, &t, 8);
	__atomic_store_n(seq, *seq + 1, __ATOMIC_RELEASE);
	__atomic_store_n(fc, f, __ATOMIC_RELEASE);
	return t;
}

static void test_layout_and_latency(void)
{
	char name[64];
	struct rig_monitor m = mon();
	struct simbd *bd = NULL;
	struct vt_err err = { "" };

	shm_name(name, sizeof(name), "lat");
	CHECK_OK(simbd_create(name, &m, 1.0, &bd, &err));
	if (!bd)
		return;
	struct simbd *bd2 = NULL;
	CHECK(simbd_create(name, &m, 1.0, &bd2, &err) == -EEXIST && !bd2);
	int fd = shm_open(name, O_RDWR, 0);
	CHECK(fd >= 0);
	struct stat st;
	CHECK(fstat(fd, &st) == 0);
	uint8_t *map = mmap(NULL, (size_t)st.st_size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
	close(fd);
	CHECK(map != MAP_FAILED);
	if (map == MAP_FAILED)
		goto out;
	CHECK(memcmp(map, "VTBDSHM1", 8) == 0);
	CHECK(u32_at(map, 8) == 1 && u32_at(map, 12) == 4096);
	CHECK(u32_at(map, 16) == 16 && u32_at(map, 20) == 8);
	CHECK(u32_at(map, 24) == 3 && u32_at(map, 28) == 1);
	CHECK(u32_at(map, 32) == 4);
	uint32_t sb = u32_at(map, 36);
	CHECK(sb % 4096 == 0 && sb >= 64 + 16 * 8 * 12);
	CHECK((size_t)st.st_size >= 4096 + 4 * (size_t)sb);
	CHECK(u64_at(map, 40) == 0);
	CHECK(u32_at(map, 48) == 60000 && u32_at(map, 52) == 2);
	uint64_t lat = u64_at(map, 56);
	CHECK(lat == 33333333);
	CHECK(simbd_latency_ns(bd) == lat);

	/* before any frame: black */
	struct simbd_snapshot *s = simbd_acquire(bd, simbd_now_ns());
	CHECK(s && s->frame == 0 && s->img.data[0] == 0);
	simbd_release(bd, s);

	int64_t t1 = raw_publish(map, 1.0f);
	s = simbd_acquire(bd, (uint64_t)t1 + lat - 1);      /* too early: previous (black) */
	CHECK(s && s->frame == 0);
	simbd_release(bd, s);
	s = simbd_acquire(bd, (uint64_t)t1 + lat);          /* lit */
	CHECK(s && s->frame == 1 && s->img.data[0] == 1.0f);
	CHECK(s && img_px(&s->img, 2, 1)[1] == 0.5f && img_px(&s->img, 2, 1)[0] == 1.0f);
	CHECK(u64_at(map, 64) == 1);
	int64_t t2 = raw_publish(map, 0.25f);
	struct simbd_snapshot *s2 = simbd_acquire(bd, (uint64_t)t2 + lat / 2);
	CHECK(s2 == s); /* still frame 1, the same shared copy */
	simbd_release(bd, s2);
	s2 = simbd_acquire(bd, (uint64_t)t2 + lat);
	CHECK(s2 && s2->frame == 2 && s2->img.data[0] == 0.25f);
	CHECK(s->img.data[0] == 1.0f); /* the old snapshot is untouched */
	simbd_release(bd, s);
	simbd_release(bd, s2);

	/* out-of-range values are clamped, NaN shows as 0 */
	raw_publish(map, 7.0f);
	s = simbd_acquire(bd, simbd_now_ns() + lat);
	CHECK(s && s->frame == 3 && s->img.data[0] == 1.0f);
	simbd_release(bd, s);
	raw_publish(map, NAN);
	s = simbd_acquire(bd, simbd_now_ns() + lat);
	CHECK(s && s->frame == 4 && s->img.data[0] == 0.0f);
	simbd_release(bd, s);
	munmap(map, (size_t)st.st_size);
out:
	simbd_destroy(bd);
	CHECK(shm_open(name, O_RDONLY, 0) < 0 && errno == ENOENT);
}

static void test_writer_ring_frozen(void)
{
	char name[64];
	struct rig_monitor m = mon();
	struct simbd *bd = NULL;
	struct simbd_writer *w = NULL;
	struct vt_err err = { "" };
	struct vt_image img = { 0 };

	shm_name(name, sizeof(name), "ring");
	m.latency_frames = 0;
	CHECK_OK(simbd_create(name, &m, 1.0, &bd, &err));
	if (!bd)
		return;
	CHECK(simbd_writer_open(name, 17, 8, &w, &err) == -VT_ECONFIG);
	CHECK(strstr(err.msg, "16x8") != NULL);
	CHECK(simbd_writer_open("/vitrine-no-such-segment", 16, 8, &w, &err) == -ENOENT);
	CHECK_OK(simbd_writer_open(name, 16, 8, &w, &err));
	CHECK_OK(img_alloc(&img, 16, 8, 3, &err));
	if (!w || !img.data)
		goto out;
	uint64_t f = 0;
	for (int i = 1; i <= 6; i++) { /* wraps the 4-slot ring */
		img.data[0] = (float)i / 10;
		CHECK_OK(simbd_writer_publish(w, &img, &f, &err));
	}
	CHECK(f == 6);
	struct simbd_snapshot *s = simbd_acquire(bd, simbd_now_ns());
	CHECK(s && s->frame == 6 && s->img.data[0] == 0.6f);
	simbd_release(bd, s);
	/* frozen: publications are ignored until the fault ends */
	simbd_fault_frozen(bd, true);
	img.data[0] = 0.9f;
	CHECK_OK(simbd_writer_publish(w, &img, &f, &err));
	s = simbd_acquire(bd, simbd_now_ns() + 1000000000ull);
	CHECK(s && s->frame == 6 && s->img.data[0] == 0.6f);
	simbd_release(bd, s);
	simbd_fault_frozen(bd, false);
	s = simbd_acquire(bd, simbd_now_ns());
	CHECK(s && s->frame == 7 && s->img.data[0] == 0.9f);
	simbd_release(bd, s);
	struct vt_image bad = { 0 };
	CHECK_OK(img_alloc(&bad, 16, 8, 1, &err));
	CHECK(simbd_writer_publish(w, &bad, NULL, &err) == -VT_ERANGE);
	img_free(&bad);
out:
	img_free(&img);
	simbd_writer_close(w);
	simbd_destroy(bd);
	CHECK(shm_open(name, O_RDONLY, 0) < 0 && errno == ENOENT);
}

static void test_bad_names(void)
{
	struct rig_monitor m = mon();
	struct simbd *bd = NULL;
	struct vt_err err = { "" };
	CHECK(simbd_create("no-slash", &m, 1.0, &bd, &err) == -VT_ECONFIG);
	CHECK(simbd_create("/a/b", &m, 1.0, &bd, &err) == -VT_ECONFIG);
	m.refresh_hz = 0;
	CHECK(simbd_create("/vitrine-x", &m, 1.0, &bd, &err) == -VT_ECONFIG);
	m = mon();
	m.width_px = 0;
	char name[64];
	shm_name(name, sizeof(name), "zero");
	CHECK(simbd_create(name, &m, 1.0, &bd, &err) == -VT_ERANGE && !bd);
	CHECK(shm_open(name, O_RDONLY, 0) < 0);
	simbd_destroy(NULL);
}

/*
 * Every value of a frame is clamped as the panel shows it (NaN, negatives
 * and -0 as 0, above 1 and +inf as 1), on a panel whose size is not a
 * multiple of the copy's and the hash's blocks; the content hash ignores
 * the frame number and changes with any one value, the last included.
 */
static void test_clamp_and_hash(void)
{
	static const float in[8] = {NAN, -1.0f, -0.0f, 0.5f, 7.0f, INFINITY, -INFINITY, 1.0f};
	static const float out[8] = {0, 0, 0, 0.5f, 1, 1, 0, 1};
	char name[64];
	struct rig_monitor m = mon();
	struct simbd *bd = NULL;
	struct simbd_writer *w = NULL;
	struct vt_err err = { "" };
	struct vt_image img = { 0 };
	uint64_t h[4] = {0};
	size_t bad = 0;

	shm_name(name, sizeof(name), "clamp");
	m.width_px = 5, m.height_px = 3, m.latency_frames = 0; /* 45 values */
	CHECK_OK(simbd_create(name, &m, 1.0, &bd, &err));
	CHECK_OK(simbd_writer_open(name, 5, 3, &w, &err));
	CHECK_OK(img_alloc(&img, 5, 3, 3, &err));
	if (!bd || !w || !img.data)
		goto out;
	for (int k = 0; k < 4; k++) {
		for (size_t i = 0; i < img_count(&img); i++)
			img.data[i] = in[i % 8];
		if (k == 2)
			img.data[44] = 0.25f;   /* the last value (the hash's tail) */
		if (k == 3)
			img.data[3] = 0.5001f;  /* one value in the first block */
		CHECK_OK(simbd_writer_publish(w, &img, NULL, &err));
		struct simbd_snapshot *s = simbd_acquire(bd, simbd_now_ns());
		CHECK(s && s->frame == (uint64_t)k + 1);
		if (!s)
			continue;
		for (size_t i = 0; i < img_count(&img); i++) {
			float want = k == 2 && i == 44 ? 0.25f : k == 3 && i == 3 ? 0.5001f : out[i % 8];
			bad += !(s->img.data[i] == want) || signbit(s->img.data[i]);
		}
		h[k] = s->hash;
		simbd_release(bd, s);
	}
	CHECK(bad == 0);
	CHECK(h[0] && h[0] == h[1]); /* same pixels, another frame: the same identity */
	CHECK(h[2] != h[0] && h[3] != h[0] && h[3] != h[2]);
out:
	img_free(&img);
	simbd_writer_close(w);
	simbd_destroy(bd);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_layout_and_latency);
	RUN(test_writer_ring_frozen);
	RUN(test_bad_names);
	RUN(test_clamp_and_hash);
	return check_done();
}
