#include "tests/sim/sim_backdrop.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#ifdef __SSE2__
#include <xmmintrin.h>

#include "lib/monoclock.h"
#endif

_Static_assert(offsetof(struct simbd_header, frame_counter) == 40, "layout");
_Static_assert(offsetof(struct simbd_header, latency_ns) == 56, "layout");
_Static_assert(offsetof(struct simbd_header, shown_frame) == 64, "layout");
_Static_assert(offsetof(struct simbd_slot, publish_ns) == 16, "layout");

struct simbd {
	char name[128];
	size_t width, height;
	size_t map_bytes, slot_bytes;
	uint8_t *map;
	uint64_t latency_ns;
	pthread_mutex_t lock;
	struct simbd_snapshot *cur;     /* what the panel showed last (one ref held here) */
	struct simbd_snapshot *black;   /* frame 0 */
	struct simbd_snapshot *frozen;  /* non-NULL while frozen (one ref held here) */
	struct simbd_snapshot *spare;   /* a released snapshot kept for the next frame (under lock) */
};

struct simbd_writer {
	size_t width, height, map_bytes, slot_bytes;
	uint8_t *map;
};

uint64_t simbd_now_ns(void) { return mono_ns(); }

static int layout(size_t w, size_t h, size_t *slot_bytes, size_t *total)
{
	size_t px;
	if (!w || !h || !img_mul_ok(w, h, 12, &px) || px > ((size_t)1 << 32))
		return -VT_ERANGE;
	*slot_bytes = (SIMBD_SLOT_HEADER + px + 4095) & ~(size_t)4095;
	*total = SIMBD_HEADER_BYTES + SIMBD_N_SLOTS * *slot_bytes;
	return 0;
}

static struct simbd_snapshot *snap_new(size_t w, size_t h)
{
	struct simbd_snapshot *s = calloc(1, sizeof(*s));
	if (!s)
		return NULL;
	if (img_alloc(&s->img, w, h, 3, NULL)) {
		free(s);
		return NULL;
	}
	s->refs_ = 1;
	return s;
}

static void snap_unref(struct simbd_snapshot *s)
{
	if (s && --s->refs_ == 0) {
		img_free(&s->img);
		free(s);
	}
}

/*
 * Snapshots of new frames (a panel-sized float image each, several MB)
 * recycle the last one released: no allocation, zeroing and page faults per
 * pattern change on the render path of the first camera that sees it.
 * Both under bd->lock.
 */
static struct simbd_snapshot *snap_take(struct simbd *bd)
{
	struct simbd_snapshot *s = bd->spare;

	if (!s)
		return snap_new(bd->width, bd->height);
	bd->spare = NULL;
	s->refs_ = 1;
	s->frame = 0;
	s->hash = 0;
	s->shot = 0;
	return s;
}

static void snap_drop(struct simbd *bd, struct simbd_snapshot *s)
{
	if (s && s->refs_ == 1 && s != bd->black && !bd->spare) {
		s->refs_ = 0;
		bd->spare = s;
		return;
	}
	snap_unref(s);
}

int simbd_create(const char *shm_name, const struct rig_monitor *m, double time_scale,
		 struct simbd **out, struct vt_err *err)
{
	struct simbd *bd;
	int fd, rc;

	*out = NULL;
	if (!shm_name || shm_name[0] != '/' || strlen(shm_name) >= 120 || strchr(shm_name + 1, '/'))
		return vt_errf(err, -VT_ECONFIG, "backdrop: bad shm name \"%s\"",
			       shm_name ? shm_name : "");
	if (!(time_scale > 0) || !(m->refresh_hz > 0) || m->latency_frames < 0)
		return vt_errf(err, -VT_ECONFIG, "backdrop %s: bad refresh %g Hz / latency %d / scale %g",
			       m->name, m->refresh_hz, m->latency_frames, time_scale);
	bd = calloc(1, sizeof(*bd));
	if (!bd)
		return vt_errf(err, -ENOMEM, "backdrop %s: out of memory", m->name);
	snprintf(bd->name, sizeof(bd->name), "%s", shm_name);
	bd->width = m->width_px;
	bd->height = m->height_px;
	pthread_mutex_init(&bd->lock, NULL);
	if (layout(bd->width, bd->height, &bd->slot_bytes, &bd->map_bytes)) {
		rc = vt_errf(err, -VT_ERANGE, "backdrop %s: bad size %zux%zu", m->name, bd->width,
			     bd->height);
		goto out_free;
	}
	bd->black = snap_new(bd->width, bd->height);
	if (!bd->black) {
		rc = vt_errf(err, -ENOMEM, "backdrop %s: out of memory", m->name);
		goto out_free;
	}
	fd = shm_open(shm_name, O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
	if (fd < 0) {
		rc = vt_errf(err, -errno, "backdrop %s: shm_open %s: %s", m->name, shm_name,
			     strerror(errno));
		bd->name[0] = 0; /* not ours: do not unlink */
		goto out_free;
	}
	if (ftruncate(fd, (off_t)bd->map_bytes) < 0) {
		rc = vt_errf(err, -errno, "backdrop %s: ftruncate %s: %s", m->name, shm_name,
			     strerror(errno));
		close(fd);
		goto out_free;
	}
	bd->map = mmap(NULL, bd->map_bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
	close(fd);
	if (bd->map == MAP_FAILED) {
		bd->map = NULL;
		rc = vt_errf(err, -errno, "backdrop %s: mmap %s: %s", m->name, shm_name,
			     strerror(errno));
		goto out_free;
	}
	bd->latency_ns = (uint64_t)llround(m->latency_frames / m->refresh_hz * 1e9 * time_scale);
	struct simbd_header *hd = (struct simbd_header *)bd->map;
	memcpy(hd->magic, SIMBD_MAGIC, 8);
	hd->version = SIMBD_VERSION;
	hd->header_bytes = SIMBD_HEADER_BYTES;
	hd->width = (uint32_t)bd->width;
	hd->height = (uint32_t)bd->height;
	hd->channels = 3;
	hd->format = SIMBD_FORMAT_F32;
	hd->n_slots = SIMBD_N_SLOTS;
	hd->slot_bytes = (uint32_t)bd->slot_bytes;
	hd->refresh_mhz = (uint32_t)llround(m->refresh_hz * 1000);
	hd->latency_frames = (uint32_t)m->latency_frames;
	hd->latency_ns = bd->latency_ns;
	__atomic_store_n(&hd->frame_counter, 0, __ATOMIC_RELEASE);
	bd->cur = bd->black;
	bd->black->refs_++;
	*out = bd;
	return 0;

out_free:
	simbd_destroy(bd);
	return rc;
}

void simbd_destroy(struct simbd *bd)
{
	if (!bd)
		return;
	if (bd->map)
		munmap(bd->map, bd->map_bytes);
	if (bd->map && bd->name[0])
		shm_unlink(bd->name);
	snap_unref(bd->cur);
	snap_unref(bd->frozen);
	snap_unref(bd->black);
	if (bd->spare) {
		bd->spare->refs_ = 1;
		snap_unref(bd->spare);
	}
	pthread_mutex_destroy(&bd->lock);
	free(bd);
}

const char *simbd_name(const struct simbd *bd) { return bd->name; }
uint64_t simbd_latency_ns(const struct simbd *bd) { return bd->latency_ns; }

static struct simbd_slot *slot_at(uint8_t *map, size_t slot_bytes, uint64_t f)
{
	return (struct simbd_slot *)(map + SIMBD_HEADER_BYTES + (f % SIMBD_N_SLOTS) * slot_bytes);
}

/*
 * Copy n floats out of a slot as the panel shows them (clamped to [0, 1],
 * NaN as 0) and return their content hash (independent of frame numbers).
 * Two passes, each near memory speed: the clamp as max-then-min (which
 * vectorises, and sends NaN to 0 as v > 0 fails), then an FNV-style
 * multiply-xor over 64-bit words (two values each) in eight independent
 * lanes folded at the end: the multiplier stays busy instead of waiting on
 * one serial chain of 1.5 M dependent multiplies (what a single-lane hash
 * of a 960x540 panel cost, ~3 ms per pattern change, on the render path of
 * the first camera that sees it; now ~0.6 ms for both passes).
 */
static inline float panel_clamp(float v)
{
	float t = v > 0 ? v : 0; /* NaN -> 0 */
	return t < 1 ? t : 1;
}

static void copy_clamped(float *restrict dst, const float *restrict src, size_t n)
{
	size_t i = 0;

#ifdef __SSE2__
	/* maxps returns its second operand when the first is NaN: max(v, 0) is panel_clamp's */
	const __m128 zero = _mm_setzero_ps(), one = _mm_set1_ps(1.0f);
	for (; i + 4 <= n; i += 4)
		_mm_storeu_ps(dst + i, _mm_min_ps(_mm_max_ps(_mm_loadu_ps(src + i), zero), one));
#endif
	for (; i < n; i++)
		dst[i] = panel_clamp(src[i]);
}

#define FNV_PRIME 0x100000001b3ull
#define LANE_STEP 0x9e3779b97f4a7c15ull

/* Lane l takes the l-th 64-bit word of every 64-byte block; the tail goes to lane 0. */
static uint64_t pixels_hash(const float *px, size_t n)
{
	const unsigned char *b = (const unsigned char *)px;
	uint64_t h0 = 0x6261636b64726f70ull, h1 = h0 + LANE_STEP, h2 = h1 + LANE_STEP;
	uint64_t h3 = h2 + LANE_STEP, h4 = h3 + LANE_STEP, h5 = h4 + LANE_STEP;
	uint64_t h6 = h5 + LANE_STEP, h7 = h6 + LANE_STEP, r = (uint64_t)n;
	size_t i = 0;

	for (; i + 16 <= n; i += 16) { /* eight chains in registers, side by side */
		uint64_t w[8];
		memcpy(w, b + 4 * i, sizeof(w));
		h0 = (h0 ^ w[0]) * FNV_PRIME;
		h1 = (h1 ^ w[1]) * FNV_PRIME;
		h2 = (h2 ^ w[2]) * FNV_PRIME;
		h3 = (h3 ^ w[3]) * FNV_PRIME;
		h4 = (h4 ^ w[4]) * FNV_PRIME;
		h5 = (h5 ^ w[5]) * FNV_PRIME;
		h6 = (h6 ^ w[6]) * FNV_PRIME;
		h7 = (h7 ^ w[7]) * FNV_PRIME;
	}
	for (; i < n; i++) {
		uint32_t w;
		memcpy(&w, b + 4 * i, sizeof(w));
		h0 = (h0 ^ w) * FNV_PRIME;
	}
	const uint64_t h[8] = {h0, h1, h2, h3, h4, h5, h6, h7};
	for (int l = 0; l < 8; l++) {
		r = (r ^ h[l]) * LANE_STEP;
		r ^= r >> 29;
	}
	return r ? r : 1;
}

/* Copy frame f out of its slot if it is stable and visible at t; NULL otherwise. */
static struct simbd_snapshot *read_slot(struct simbd *bd, uint64_t f, uint64_t t, bool *visible)
{
	struct simbd_slot *s = slot_at(bd->map, bd->slot_bytes, f);
	size_t n = bd->width * bd->height * 3;

	*visible = false;
	for (int attempt = 0; attempt < 4; attempt++) {
		uint64_t q1 = __atomic_load_n(&s->seq, __ATOMIC_ACQUIRE);
		if (q1 & 1)
			return NULL; /* being rewritten: f is gone */
		uint64_t fr = __atomic_load_n(&s->frame, __ATOMIC_RELAXED);
		int64_t pub = __atomic_load_n(&s->publish_ns, __ATOMIC_RELAXED);
		uint64_t shot = __atomic_load_n(&s->shot, __ATOMIC_RELAXED);
		if (fr != f)
			return NULL;
		if (pub < 0 || (uint64_t)pub + bd->latency_ns > t)
			return NULL; /* not lit yet */
		*visible = true;
		if (bd->cur && bd->cur->frame == f) {
			bd->cur->refs_++;
			return bd->cur;
		}
		struct simbd_snapshot *snap = snap_take(bd);
		if (!snap)
			return NULL;
		const float *src = (const float *)((uint8_t *)s + SIMBD_SLOT_HEADER);
		copy_clamped(snap->img.data, src, n);
		__atomic_thread_fence(__ATOMIC_ACQUIRE);
		if (__atomic_load_n(&s->seq, __ATOMIC_RELAXED) == q1) {
			snap->frame = f;
			snap->hash = pixels_hash(snap->img.data, n);
			snap->shot = shot;
			return snap;
		}
		snap_drop(bd, snap);
	}
	return NULL;
}

struct simbd_snapshot *simbd_acquire(struct simbd *bd, uint64_t t_ns)
{
	struct simbd_header *hd = (struct simbd_header *)bd->map;
	struct simbd_snapshot *snap = NULL;

	pthread_mutex_lock(&bd->lock);
	if (bd->frozen) {
		snap = bd->frozen;
		snap->refs_++;
		goto out;
	}
	uint64_t F = __atomic_load_n(&hd->frame_counter, __ATOMIC_ACQUIRE);
	for (uint64_t f = F; f >= 1 && f + SIMBD_N_SLOTS > F; f--) {
		bool visible;
		snap = read_slot(bd, f, t_ns, &visible);
		if (snap || visible)
			break;
	}
	if (snap && snap != bd->cur) {
		if (!bd->cur || snap->frame > bd->cur->frame) {
			snap_drop(bd, bd->cur);
			bd->cur = snap;
			snap->refs_++;
		}
	}
	if (!snap) { /* nothing newer visible (or readable): what was shown stays */
		snap = bd->cur;
		snap->refs_++;
	}
	__atomic_store_n(&hd->shown_frame, snap->frame, __ATOMIC_RELAXED);
out:
	pthread_mutex_unlock(&bd->lock);
	return snap;
}

/* When frame f is lit (publish + latency), or -1 if its slot no longer holds it. Under bd->lock. */
static int64_t lit_at(struct simbd *bd, uint64_t f)
{
	struct simbd_slot *s = slot_at(bd->map, bd->slot_bytes, f);
	uint64_t q1 = __atomic_load_n(&s->seq, __ATOMIC_ACQUIRE);
	uint64_t fr = __atomic_load_n(&s->frame, __ATOMIC_RELAXED);
	int64_t pub = __atomic_load_n(&s->publish_ns, __ATOMIC_RELAXED);

	__atomic_thread_fence(__ATOMIC_ACQUIRE);
	if ((q1 & 1) || fr != f || pub < 0 || __atomic_load_n(&s->seq, __ATOMIC_RELAXED) != q1)
		return -1;
	return pub + (int64_t)bd->latency_ns;
}

uint64_t simbd_frame_at(struct simbd *bd, uint64_t t_ns)
{
	struct simbd_header *hd = (struct simbd_header *)bd->map;
	uint64_t shown;

	pthread_mutex_lock(&bd->lock);
	if (bd->frozen) {
		shown = bd->frozen->frame;
	} else {
		uint64_t F = __atomic_load_n(&hd->frame_counter, __ATOMIC_ACQUIRE);
		shown = bd->cur ? bd->cur->frame : 0;
		for (uint64_t f = F; f >= 1 && f + SIMBD_N_SLOTS > F && f > shown; f--) {
			int64_t lit = lit_at(bd, f);
			if (lit >= 0 && (uint64_t)lit <= t_ns) {
				shown = f;
				break;
			}
		}
	}
	pthread_mutex_unlock(&bd->lock);
	return shown;
}

size_t simbd_window(struct simbd *bd, uint64_t t0_ns, uint64_t t1_ns,
		    struct simbd_snapshot **snap, double *share, size_t max)
{
	struct simbd_header *hd = (struct simbd_header *)bd->map;
	uint64_t from[SIMBD_N_SLOTS + 1];
	size_t n = 0;

	if (!max || !(snap[0] = simbd_acquire(bd, t0_ns)))
		return 0;
	from[n++] = t0_ns;
	pthread_mutex_lock(&bd->lock);
	bool frozen = bd->frozen != NULL;
	pthread_mutex_unlock(&bd->lock);
	/* the frames lit after the first and before t1, in order (lit times grow with f) */
	uint64_t F = __atomic_load_n(&hd->frame_counter, __ATOMIC_ACQUIRE);
	for (uint64_t f = snap[0]->frame + 1; !frozen && t1_ns > t0_ns && f <= F && n < max &&
					       n <= SIMBD_N_SLOTS; f++) {
		if (f + SIMBD_N_SLOTS <= F)
			continue; /* overwritten: its time goes to the frame before */
		pthread_mutex_lock(&bd->lock);
		int64_t lit = lit_at(bd, f);
		pthread_mutex_unlock(&bd->lock);
		if (lit < 0 || (uint64_t)lit >= t1_ns)
			break;
		if ((uint64_t)lit <= t0_ns)
			continue;
		struct simbd_snapshot *s = simbd_acquire(bd, (uint64_t)lit);
		if (!s) {
			for (size_t i = 0; i < n; i++)
				simbd_release(bd, snap[i]);
			return 0;
		}
		if (s->frame == snap[n - 1]->frame) { /* not readable: stays the frame before */
			simbd_release(bd, s);
			continue;
		}
		snap[n] = s;
		from[n++] = (uint64_t)lit;
	}
	double span = t1_ns > t0_ns ? (double)(t1_ns - t0_ns) : 1;
	for (size_t i = 0; i < n; i++)
		share[i] = n == 1 ? 1 : (double)((i + 1 < n ? from[i + 1] : t1_ns) - from[i]) / span;
	return n;
}

void simbd_release(struct simbd *bd, struct simbd_snapshot *s)
{
	if (!s)
		return;
	pthread_mutex_lock(&bd->lock);
	snap_drop(bd, s);
	pthread_mutex_unlock(&bd->lock);
}

void simbd_fault_frozen(struct simbd *bd, bool on)
{
	if (on) {
		struct simbd_snapshot *s = simbd_acquire(bd, simbd_now_ns());
		pthread_mutex_lock(&bd->lock);
		if (!bd->frozen)
			bd->frozen = s;
		else
			snap_unref(s);
		pthread_mutex_unlock(&bd->lock);
	} else {
		pthread_mutex_lock(&bd->lock);
		snap_unref(bd->frozen);
		bd->frozen = NULL;
		pthread_mutex_unlock(&bd->lock);
	}
}

int simbd_writer_open(const char *shm_name, size_t width, size_t height,
		      struct simbd_writer **out, struct vt_err *err)
{
	struct simbd_writer *w;
	struct stat st;
	int fd;

	*out = NULL;
	fd = shm_open(shm_name, O_RDWR | O_CLOEXEC, 0);
	if (fd < 0)
		return vt_errf(err, -errno, "backdrop writer: shm_open %s: %s", shm_name,
			       strerror(errno));
	if (fstat(fd, &st) < 0 || (size_t)st.st_size < SIMBD_HEADER_BYTES) {
		close(fd);
		return vt_errf(err, -VT_EFORMAT, "backdrop writer: %s: too small", shm_name);
	}
	w = calloc(1, sizeof(*w));
	if (!w) {
		close(fd);
		return vt_errf(err, -ENOMEM, "backdrop writer: out of memory");
	}
	w->map_bytes = (size_t)st.st_size;
	w->map = mmap(NULL, w->map_bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
	close(fd);
	if (w->map == MAP_FAILED) {
		free(w);
		return vt_errf(err, -errno, "backdrop writer: mmap %s: %s", shm_name,
			       strerror(errno));
	}
	const struct simbd_header *hd = (const struct simbd_header *)w->map;
	int rc = 0;
	if (memcmp(hd->magic, SIMBD_MAGIC, 8) || hd->version != SIMBD_VERSION)
		rc = vt_errf(err, -VT_EFORMAT, "backdrop writer: %s: not a vitrine backdrop v1",
			     shm_name);
	else if ((width && hd->width != width) || (height && hd->height != height) ||
		 hd->channels != 3 || hd->format != SIMBD_FORMAT_F32)
		rc = vt_errf(err, -VT_ECONFIG, "backdrop writer: %s: is %ux%u, expected %zux%zu",
			     shm_name, hd->width, hd->height, width, height);
	else if ((size_t)hd->header_bytes + (size_t)hd->n_slots * hd->slot_bytes > w->map_bytes ||
		 hd->n_slots != SIMBD_N_SLOTS || hd->header_bytes != SIMBD_HEADER_BYTES ||
		 hd->slot_bytes < SIMBD_SLOT_HEADER + (size_t)hd->width * hd->height * 12)
		rc = vt_errf(err, -VT_EFORMAT, "backdrop writer: %s: bad slot layout", shm_name);
	if (rc) {
		munmap(w->map, w->map_bytes);
		free(w);
		return rc;
	}
	w->width = hd->width;
	w->height = hd->height;
	w->slot_bytes = hd->slot_bytes;
	*out = w;
	return 0;
}

int simbd_writer_publish(struct simbd_writer *w, const struct vt_image *img, uint64_t *frame,
			 struct vt_err *err)
{
	struct simbd_header *hd = (struct simbd_header *)w->map;

	if (img->width != w->width || img->height != w->height || img->channels != 3)
		return vt_errf(err, -VT_ERANGE, "backdrop writer: image %zux%zux%zu, panel %zux%zux3",
			       img->width, img->height, img->channels, w->width, w->height);
	uint64_t f = __atomic_load_n(&hd->frame_counter, __ATOMIC_ACQUIRE) + 1;
	struct simbd_slot *s = slot_at(w->map, w->slot_bytes, f);
	__atomic_store_n(&s->seq, s->seq + 1, __ATOMIC_RELAXED);
	__atomic_thread_fence(__ATOMIC_RELEASE);
	memcpy((uint8_t *)s + SIMBD_SLOT_HEADER, img->data, w->width * w->height * 12);
	s->frame = f;
	s->publish_ns = (int64_t)simbd_now_ns();
	__atomic_store_n(&s->seq, s->seq + 1, __ATOMIC_RELEASE);
	__atomic_store_n(&hd->frame_counter, f, __ATOMIC_RELEASE);
	if (frame)
		*frame = f;
	return 0;
}

void simbd_writer_size(const struct simbd_writer *w, size_t *width, size_t *height)
{
	*width = w->width;
	*height = w->height;
}

void simbd_writer_close(struct simbd_writer *w)
{
	if (!w)
		return;
	munmap(w->map, w->map_bytes);
	free(w);
}
