/*
 * backdrop_shm — the backdrop backend for the simulator's shared-memory
 * framebuffers (drivers/backdrop-shm.md): segment "<prefix>-<monitor>",
 * opened (never created), header checked against the rig, frames published
 * into a ring of slots under a sequence lock; a frame rendered ahead is
 * rendered into its slot (seq odd until it is published, so the simulator
 * never reads it half-drawn) and published without a copy.
 */
#include "drivers/backdrop_backend.h"

#include <errno.h>
#include <fcntl.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#define SHM_MAGIC "VTBDSHM1"
#define SLOT_HEADER 64

struct seg {
	char name[256];
	unsigned char *base;
	size_t size;
	uint32_t header_bytes, n_slots, slot_bytes;
};

/* A frame being written in place (begin_frame): its number and the odd seq it holds. */
struct pending {
	bool on;
	uint64_t f, q;
};

struct shm {
	struct seg seg[RIG_MAX_MONITORS];
	struct pending pend[RIG_MAX_MONITORS];
};

static uint32_t rd32(const unsigned char *p)
{
	uint32_t v;

	memcpy(&v, p, 4);
	return v;
}

static uint64_t rd64(const unsigned char *p)
{
	uint64_t v;

	memcpy(&v, p, 8);
	return v;
}

static int open_seg(struct seg *s, const char *name, const struct rig_monitor *m,
		    uint64_t *latency_ns, struct vt_err *err)
{
	struct stat st;
	unsigned char *h;
	int fd;

	snprintf(s->name, sizeof(s->name), "%s", name);
	fd = shm_open(name, O_RDWR | O_CLOEXEC, 0);
	if (fd < 0)
		return vt_errf(err, errno == ENOENT ? -VT_EMISSING : -errno,
			       "backdrop %s: shared memory %s: %s (is scansim serve running?)",
			       m->name, name, strerror(errno));
	if (fstat(fd, &st) < 0 || st.st_size < 4096) {
		close(fd);
		return vt_errf(err, -VT_EFORMAT, "backdrop %s: %s is too small for a header",
			       m->name, name);
	}
	s->size = (size_t)st.st_size;
	s->base = mmap(NULL, s->size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
	close(fd);
	if (s->base == MAP_FAILED) {
		s->base = NULL;
		return vt_errf(err, -errno, "backdrop %s: mmap %s: %s", m->name, name,
			       strerror(errno));
	}
	h = s->base;
	if (memcmp(h, SHM_MAGIC, 8))
		return vt_errf(err, -VT_EFORMAT, "backdrop %s: %s: magic is not VTBDSHM1", m->name,
			       name);
	if (rd32(h + 8) != 1)
		return vt_errf(err, -VT_EFORMAT, "backdrop %s: %s: version %u, expected 1", m->name,
			       name, rd32(h + 8));
	s->header_bytes = rd32(h + 12);
	if (rd32(h + 16) != m->width_px || rd32(h + 20) != m->height_px)
		return vt_errf(err, -VT_ECONFIG,
			       "backdrop %s: %s: width x height %u x %u, the rig says %zu x %zu",
			       m->name, name, rd32(h + 16), rd32(h + 20), m->width_px, m->height_px);
	if (rd32(h + 24) != 3 || rd32(h + 28) != 1)
		return vt_errf(err, -VT_EFORMAT,
			       "backdrop %s: %s: channels %u format %u, expected 3 and 1 (float32)",
			       m->name, name, rd32(h + 24), rd32(h + 28));
	s->n_slots = rd32(h + 32);
	s->slot_bytes = rd32(h + 36);
	if (s->header_bytes < 4096 || s->n_slots < 2 || s->n_slots > 64 ||
	    s->slot_bytes < SLOT_HEADER + m->width_px * m->height_px * 12 ||
	    (uint64_t)s->header_bytes + (uint64_t)s->n_slots * s->slot_bytes > s->size)
		return vt_errf(err, -VT_EFORMAT,
			       "backdrop %s: %s: header_bytes %u, %u slots of %u bytes do not fit "
			       "in %zu bytes",
			       m->name, name, s->header_bytes, s->n_slots, s->slot_bytes, s->size);
	*latency_ns = rd64(h + 56);
	return 0;
}

static void close_segs(struct backdrop *bd)
{
	struct shm *p = bd->priv;

	if (!p)
		return;
	for (size_t m = 0; m < RIG_MAX_MONITORS; m++)
		if (p->seg[m].base)
			munmap(p->seg[m].base, p->seg[m].size);
	free(p);
	bd->priv = NULL;
}

static int shm_bd_open(struct backdrop *bd, const char *prefix, struct vt_err *err)
{
	struct shm *p = calloc(1, sizeof(*p));
	int rc;

	if (!p)
		return vt_errf(err, -ENOMEM, "backdrop: out of memory");
	bd->priv = p;
	if (!*prefix || *prefix != '/' || strlen(prefix) > 200) {
		close_segs(bd);
		return vt_errf(err, -VT_ECONFIG, "backdrop shm:%s: the prefix must start with '/'",
			       prefix);
	}
	for (size_t m = 0; m < bd->n_monitors; m++) {
		char name[256];
		snprintf(name, sizeof(name), "%s-%s", prefix, bd->mon[m].name);
		rc = open_seg(&p->seg[m], name, &bd->mon[m], &bd->latency_ns[m], err);
		if (rc) {
			close_segs(bd);
			return rc;
		}
	}
	return 0;
}

/* Open the next frame's slot for writing (seq odd); returns its pixels. */
static float *shm_bd_begin(struct backdrop *bd, int m)
{
	struct shm *p = bd->priv;
	struct seg *s = &p->seg[m];
	struct pending *pd = &p->pend[m];
	_Atomic uint64_t *counter = (_Atomic uint64_t *)(void *)(s->base + 40);
	uint64_t f = atomic_load_explicit(counter, memory_order_acquire) + 1;
	unsigned char *slot = s->base + s->header_bytes + (size_t)(f % s->n_slots) * s->slot_bytes;
	_Atomic uint64_t *seq = (_Atomic uint64_t *)(void *)slot;

	if (!pd->on || pd->f != f) {
		uint64_t q = atomic_load_explicit(seq, memory_order_relaxed);
		/* a writer killed mid-frame left seq odd: start from the next even value */
		if (q & 1)
			q++;
		/* seq odd while the slot is written (drivers/backdrop-shm.md) */
		atomic_store_explicit(seq, q + 1, memory_order_relaxed);
		atomic_thread_fence(memory_order_release);
		pd->on = true;
		pd->f = f;
		pd->q = q;
	}
	return (float *)(void *)(slot + SLOT_HEADER);
}

/* Publish the frame begun: number, time, seq even again, then the counter. */
static int shm_bd_publish_begun(struct backdrop *bd, int m, struct vt_err *err)
{
	struct shm *p = bd->priv;
	struct seg *s = &p->seg[m];
	struct pending *pd = &p->pend[m];
	_Atomic uint64_t *counter = (_Atomic uint64_t *)(void *)(s->base + 40);
	uint64_t f = pd->f;
	unsigned char *slot = s->base + s->header_bytes + (size_t)(f % s->n_slots) * s->slot_bytes;
	_Atomic uint64_t *seq = (_Atomic uint64_t *)(void *)slot;
	int64_t now;

	if (!pd->on || atomic_load_explicit(counter, memory_order_acquire) + 1 != f)
		return vt_errf(err, -VT_EDEVICE, "backdrop %s: %s: no frame begun to publish",
			       bd->mon[m].name, s->name);
	pd->on = false;
	memcpy(slot + 8, &f, 8);
	now = (int64_t)bd_now_ns();
	memcpy(slot + 16, &now, 8);
	memcpy(slot + 24, &bd->shot, 8);
	atomic_store_explicit(seq, pd->q + 2, memory_order_release);
	atomic_store_explicit(counter, f, memory_order_release);
	/* the latency may be re-read: the simulator may change its time scale */
	bd->latency_ns[m] = rd64(s->base + 56);
	bd->lit_at_ns[m] = (uint64_t)now + bd->latency_ns[m]; /* the panel's own rule */
	bd->visible_at_ns[m] = bd->lit_at_ns[m] + 200000; /* + 0.2 ms margin */
	return 0;
}

static int shm_bd_publish(struct backdrop *bd, int m, const struct vt_image *img,
			  struct vt_err *err)
{
	float *px = shm_bd_begin(bd, m);

	memcpy(px, img->data, img->width * img->height * 3 * sizeof(float));
	return shm_bd_publish_begun(bd, m, err);
}

const struct bd_ops bd_shm_ops = {
	.name = "shm",
	.open = shm_bd_open,
	.close = close_segs,
	.publish = shm_bd_publish,
	.begin_frame = shm_bd_begin,
	.publish_begun = shm_bd_publish_begun,
};
