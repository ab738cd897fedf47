/*
 * backdrop_drm — the backdrop backend for the lab PC: DRM/KMS through the
 * kernel's mode-setting ioctls (the stable uAPI of drm.h / drm_mode.h,
 * declared here so that no libdrm headers are needed at build time).
 *
 * "drm:/dev/dri/card0" drives the first connected connectors in order (back,
 * then bottom); "drm:/dev/dri/card0@42,57" names the connector ids. Per
 * monitor: the mode of the rig's width_px x height_px with the highest
 * refresh (else the preferred one), two XRGB8888 dumb buffers, the first
 * frame set with SETCRTC, every later one with a page flip whose vblank
 * event (CLOCK_MONOTONIC) plus latency_frames refreshes is when it is on
 * the glass. Needs DRM master (no compositor on those outputs).
 */
#include "drivers/backdrop_backend.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include "lib/log.h"

/* --- the kernel's DRM mode-setting uAPI (include/uapi/drm/drm.h, drm_mode.h) --- */
struct drm_mode_modeinfo {
	uint32_t clock;
	uint16_t hdisplay, hsync_start, hsync_end, htotal, hskew;
	uint16_t vdisplay, vsync_start, vsync_end, vtotal, vscan;
	uint32_t vrefresh;
	uint32_t flags;
	uint32_t type;
	char name[32];
};
struct drm_mode_card_res {
	uint64_t fb_id_ptr, crtc_id_ptr, connector_id_ptr, encoder_id_ptr;
	uint32_t count_fbs, count_crtcs, count_connectors, count_encoders;
	uint32_t min_width, max_width, min_height, max_height;
};
struct drm_mode_crtc {
	uint64_t set_connectors_ptr;
	uint32_t count_connectors;
	uint32_t crtc_id, fb_id, x, y, gamma_size, mode_valid;
	struct drm_mode_modeinfo mode;
};
struct drm_mode_get_encoder {
	uint32_t encoder_id, encoder_type, crtc_id, possible_crtcs, possible_clones;
};
struct drm_mode_get_connector {
	uint64_t encoders_ptr, modes_ptr, props_ptr, prop_values_ptr;
	uint32_t count_modes, count_props, count_encoders;
	uint32_t encoder_id, connector_id, connector_type, connector_type_id;
	uint32_t connection, mm_width, mm_height, subpixel, pad;
};
struct drm_mode_fb_cmd {
	uint32_t fb_id, width, height, pitch, bpp, depth, handle;
};
struct drm_mode_crtc_page_flip {
	uint32_t crtc_id, fb_id, flags, reserved;
	uint64_t user_data;
};
struct drm_mode_create_dumb {
	uint32_t height, width, bpp, flags, handle, pitch;
	uint64_t size;
};
struct drm_mode_map_dumb {
	uint32_t handle, pad;
	uint64_t offset;
};
struct drm_mode_destroy_dumb {
	uint32_t handle;
};
struct drm_event {
	uint32_t type, length;
};
struct drm_event_vblank {
	struct drm_event base;
	uint64_t user_data;
	uint32_t tv_sec, tv_usec, sequence, crtc_id;
};
#define DRM_IOCTL_BASE 'd'
#define DRM_IOCTL_SET_MASTER _IO(DRM_IOCTL_BASE, 0x1e)
#define DRM_IOCTL_MODE_GETRESOURCES _IOWR(DRM_IOCTL_BASE, 0xA0, struct drm_mode_card_res)
#define DRM_IOCTL_MODE_SETCRTC _IOWR(DRM_IOCTL_BASE, 0xA2, struct drm_mode_crtc)
#define DRM_IOCTL_MODE_GETENCODER _IOWR(DRM_IOCTL_BASE, 0xA6, struct drm_mode_get_encoder)
#define DRM_IOCTL_MODE_GETCONNECTOR _IOWR(DRM_IOCTL_BASE, 0xA7, struct drm_mode_get_connector)
#define DRM_IOCTL_MODE_ADDFB _IOWR(DRM_IOCTL_BASE, 0xAE, struct drm_mode_fb_cmd)
#define DRM_IOCTL_MODE_RMFB _IOWR(DRM_IOCTL_BASE, 0xAF, unsigned int)
#define DRM_IOCTL_MODE_PAGE_FLIP _IOWR(DRM_IOCTL_BASE, 0xB0, struct drm_mode_crtc_page_flip)
#define DRM_IOCTL_MODE_CREATE_DUMB _IOWR(DRM_IOCTL_BASE, 0xB2, struct drm_mode_create_dumb)
#define DRM_IOCTL_MODE_MAP_DUMB _IOWR(DRM_IOCTL_BASE, 0xB3, struct drm_mode_map_dumb)
#define DRM_IOCTL_MODE_DESTROY_DUMB _IOWR(DRM_IOCTL_BASE, 0xB4, struct drm_mode_destroy_dumb)
#define DRM_MODE_PAGE_FLIP_EVENT 0x01
#define DRM_EVENT_FLIP_COMPLETE 0x02
#define DRM_MODE_TYPE_PREFERRED (1 << 3)
#define DRM_MODE_CONNECTED 1
/* --- end of uAPI --- */

#define MAX_CONN 16
#define MAX_MODES 128
#define FLIP_TIMEOUT_MS 500

struct dumb {
	uint32_t handle, pitch, fb_id;
	uint64_t size;
	uint32_t *map;
};

struct output {
	uint32_t connector, crtc;
	struct drm_mode_modeinfo mode;
	uint64_t period_ns;
	struct dumb buf[2];
	int front;              /* buffer on screen */
	bool crtc_set;
};

struct drm {
	int fd;
	char path[256];
	struct output out[RIG_MAX_MONITORS];
};

static int xioctl(int fd, unsigned long req, void *arg)
{
	int r;

	do
		r = ioctl(fd, req, arg);
	while (r < 0 && (errno == EINTR || errno == EAGAIN));
	return r < 0 ? -errno : 0;
}

static void destroy_dumb(int fd, struct dumb *d)
{
	if (d->map)
		munmap(d->map, d->size);
	if (d->fb_id)
		xioctl(fd, DRM_IOCTL_MODE_RMFB, &d->fb_id);
	if (d->handle) {
		struct drm_mode_destroy_dumb dd = {d->handle};
		xioctl(fd, DRM_IOCTL_MODE_DESTROY_DUMB, &dd);
	}
	memset(d, 0, sizeof(*d));
}

static int create_dumb(int fd, unsigned w, unsigned h, struct dumb *d, struct vt_err *err)
{
	struct drm_mode_create_dumb c = {.height = h, .width = w, .bpp = 32};
	struct drm_mode_fb_cmd fb = {0};
	struct drm_mode_map_dumb mp = {0};
	int rc;

	memset(d, 0, sizeof(*d));
	if ((rc = xioctl(fd, DRM_IOCTL_MODE_CREATE_DUMB, &c)))
		return vt_errf(err, rc, "backdrop drm: CREATE_DUMB %ux%u: %s", w, h, strerror(-rc));
	d->handle = c.handle;
	d->pitch = c.pitch;
	d->size = c.size;
	fb.width = w;
	fb.height = h;
	fb.pitch = c.pitch;
	fb.bpp = 32;
	fb.depth = 24;
	fb.handle = c.handle;
	if ((rc = xioctl(fd, DRM_IOCTL_MODE_ADDFB, &fb)))
		goto fail;
	d->fb_id = fb.fb_id;
	mp.handle = c.handle;
	if ((rc = xioctl(fd, DRM_IOCTL_MODE_MAP_DUMB, &mp)))
		goto fail;
	d->map = mmap(NULL, d->size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, (off_t)mp.offset);
	if (d->map == MAP_FAILED) {
		d->map = NULL;
		rc = -errno;
		goto fail;
	}
	memset(d->map, 0, d->size);
	return 0;
fail:
	destroy_dumb(fd, d);
	return vt_errf(err, rc, "backdrop drm: framebuffer %ux%u: %s", w, h, strerror(-rc));
}

/* Connectors that are connected, in id order, or the ids given. */
static int find_outputs(struct backdrop *bd, struct drm *p, const char *ids, struct vt_err *err)
{
	struct drm_mode_card_res res = {0};
	uint32_t conn[MAX_CONN], crtcs[MAX_CONN], encs[MAX_CONN];
	uint32_t used_crtc = 0;
	size_t n_out = 0;
	int rc;

	if ((rc = xioctl(p->fd, DRM_IOCTL_MODE_GETRESOURCES, &res)))
		return vt_errf(err, rc, "backdrop drm %s: not a KMS device: %s", p->path,
			       strerror(-rc));
	if (res.count_connectors > MAX_CONN)
		res.count_connectors = MAX_CONN;
	if (res.count_crtcs > MAX_CONN)
		res.count_crtcs = MAX_CONN;
	if (res.count_encoders > MAX_CONN)
		res.count_encoders = MAX_CONN;
	res.connector_id_ptr = (uint64_t)(uintptr_t)conn;
	res.crtc_id_ptr = (uint64_t)(uintptr_t)crtcs;
	res.encoder_id_ptr = (uint64_t)(uintptr_t)encs;
	res.count_fbs = 0;
	if ((rc = xioctl(p->fd, DRM_IOCTL_MODE_GETRESOURCES, &res)))
		return vt_errf(err, rc, "backdrop drm %s: GETRESOURCES: %s", p->path, strerror(-rc));
	for (uint32_t i = 0; i < res.count_connectors && n_out < bd->n_monitors; i++) {
		struct drm_mode_modeinfo modes[MAX_MODES];
		struct drm_mode_get_connector gc = {0};
		uint32_t cenc[MAX_CONN];
		struct bd_mode bm[MAX_MODES];
		const struct rig_monitor *m = &bd->mon[n_out];
		int k;

		if (ids && *ids) {
			/* explicit list: take connector i only if named in it */
			char want[32];
			snprintf(want, sizeof(want), "%u", conn[i]);
			const char *s = ids;
			bool named = false;
			while (*s) {
				size_t l = strcspn(s, ",");
				if (l == strlen(want) && !strncmp(s, want, l))
					named = true;
				s += l + (s[l] == ',');
			}
			if (!named)
				continue;
		}
		gc.connector_id = conn[i];
		if (xioctl(p->fd, DRM_IOCTL_MODE_GETCONNECTOR, &gc))
			continue;
		if (gc.connection != DRM_MODE_CONNECTED || gc.count_modes == 0)
			continue;
		if (gc.count_modes > MAX_MODES)
			gc.count_modes = MAX_MODES;
		if (gc.count_encoders > MAX_CONN)
			gc.count_encoders = MAX_CONN;
		gc.modes_ptr = (uint64_t)(uintptr_t)modes;
		gc.encoders_ptr = (uint64_t)(uintptr_t)cenc;
		gc.count_props = 0;
		if (xioctl(p->fd, DRM_IOCTL_MODE_GETCONNECTOR, &gc))
			continue;
		for (uint32_t j = 0; j < gc.count_modes; j++) {
			uint64_t tot = (uint64_t)modes[j].htotal * modes[j].vtotal;
			bm[j].width = modes[j].hdisplay;
			bm[j].height = modes[j].vdisplay;
			bm[j].refresh_mhz =
				tot ? (unsigned)((uint64_t)modes[j].clock * 1000000u / tot) : 0;
			bm[j].preferred = modes[j].type & DRM_MODE_TYPE_PREFERRED;
		}
		k = bd_choose_mode(bm, gc.count_modes, (unsigned)m->width_px, (unsigned)m->height_px);
		if (k < 0)
			continue;
		if (bm[k].width != m->width_px || bm[k].height != m->height_px)
			vt_warn("backdrop", "drm %s: connector %u has no %zux%zu mode; using %ux%u "
				"(patterns are rendered at the rig's size, top-left)",
				p->path, conn[i], m->width_px, m->height_px, bm[k].width, bm[k].height);
		/* a CRTC this connector's encoders can drive, not taken yet */
		uint32_t crtc = 0;
		for (uint32_t e = 0; e < gc.count_encoders && !crtc; e++) {
			struct drm_mode_get_encoder ge = {.encoder_id = cenc[e]};
			if (xioctl(p->fd, DRM_IOCTL_MODE_GETENCODER, &ge))
				continue;
			for (uint32_t c = 0; c < res.count_crtcs; c++)
				if ((ge.possible_crtcs & (1u << c)) && !(used_crtc & (1u << c))) {
					crtc = crtcs[c];
					used_crtc |= 1u << c;
					break;
				}
		}
		if (!crtc)
			continue;
		struct output *o = &p->out[n_out];
		o->connector = conn[i];
		o->crtc = crtc;
		o->mode = modes[k];
		o->period_ns = bm[k].refresh_mhz ? 1000000000000ull / bm[k].refresh_mhz : 16666667;
		bd->latency_ns[n_out] = (uint64_t)m->latency_frames * o->period_ns;
		for (int b = 0; b < 2; b++)
			if ((rc = create_dumb(p->fd, o->mode.hdisplay, o->mode.vdisplay, &o->buf[b],
					      err)))
				return rc;
		n_out++;
	}
	if (n_out < bd->n_monitors)
		return vt_errf(err, -VT_EMISSING,
			       "backdrop drm %s: %zu usable connected outputs, the rig has %zu "
			       "monitors", p->path, n_out, bd->n_monitors);
	return 0;
}

static void drm_close(struct backdrop *bd)
{
	struct drm *p = bd->priv;

	if (!p)
		return;
	for (size_t m = 0; m < RIG_MAX_MONITORS; m++)
		for (int b = 0; b < 2; b++)
			if (p->out[m].buf[b].handle)
				destroy_dumb(p->fd, &p->out[m].buf[b]);
	if (p->fd >= 0)
		close(p->fd);
	free(p);
	bd->priv = NULL;
}

static int drm_open(struct backdrop *bd, const char *arg, struct vt_err *err)
{
	struct drm *p = calloc(1, sizeof(*p));
	const char *at;
	int rc;

	if (!p)
		return vt_errf(err, -ENOMEM, "backdrop: out of memory");
	bd->priv = p;
	at = strchr(arg, '@');
	snprintf(p->path, sizeof(p->path), "%.*s", at ? (int)(at - arg) : (int)strlen(arg), arg);
	p->fd = open(p->path, O_RDWR | O_CLOEXEC);
	if (p->fd < 0) {
		rc = vt_errf(err, -errno, "backdrop drm %s: %s", p->path, strerror(errno));
		drm_close(bd);
		return rc;
	}
	if (xioctl(p->fd, DRM_IOCTL_SET_MASTER, NULL))
		vt_warn("backdrop", "drm %s: not DRM master (a compositor owns it?); mode setting "
			"may fail", p->path);
	rc = find_outputs(bd, p, at ? at + 1 : NULL, err);
	if (rc)
		drm_close(bd);
	return rc;
}

/* Wait for our flip's vblank event; its timestamp (CLOCK_MONOTONIC ns) into *t_ns. */
static int wait_flip(struct drm *p, uint32_t crtc, uint64_t *t_ns, struct vt_err *err)
{
	uint64_t deadline = bd_now_ns() + FLIP_TIMEOUT_MS * 1000000ull;

	for (;;) {
		char buf[1024];
		uint64_t now = bd_now_ns();
		struct pollfd pf = {p->fd, POLLIN, 0};
		ssize_t n;
		if (now >= deadline)
			return vt_errf(err, -VT_ETIMEOUT, "backdrop drm %s: no vblank event within %d ms",
				       p->path, FLIP_TIMEOUT_MS);
		if (poll(&pf, 1, (int)((deadline - now) / 1000000u) + 1) <= 0)
			continue;
		n = read(p->fd, buf, sizeof(buf));
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0)
			return vt_errf(err, -errno, "backdrop drm %s: reading events: %s", p->path,
				       strerror(errno));
		for (ssize_t off = 0; off + (ssize_t)sizeof(struct drm_event) <= n;) {
			struct drm_event e;
			memcpy(&e, buf + off, sizeof(e));
			if (e.length < sizeof(e) || off + (ssize_t)e.length > n)
				break;
			if (e.type == DRM_EVENT_FLIP_COMPLETE &&
			    e.length >= sizeof(struct drm_event_vblank)) {
				struct drm_event_vblank v;
				memcpy(&v, buf + off, sizeof(v));
				if (v.user_data == crtc) {
					*t_ns = (uint64_t)v.tv_sec * 1000000000u +
						(uint64_t)v.tv_usec * 1000u;
					return 0;
				}
			}
			off += e.length;
		}
	}
}

static int drm_publish(struct backdrop *bd, int m, const struct vt_image *img,
		       struct vt_err *err)
{
	struct drm *p = bd->priv;
	struct output *o = &p->out[m];
	int back = o->crtc_set ? 1 - o->front : o->front;
	struct dumb *d = &o->buf[back];
	size_t w = img->width < o->mode.hdisplay ? img->width : o->mode.hdisplay;
	size_t h = img->height < o->mode.vdisplay ? img->height : o->mode.vdisplay;
	uint64_t t = 0;
	int rc;

	for (size_t y = 0; y < h; y++)
		bd_rgb_to_xrgb8888(img->data + y * img->width * 3, w,
				   (uint32_t *)((char *)d->map + y * d->pitch));
	if (!o->crtc_set) {
		struct drm_mode_crtc sc = {0};
		sc.set_connectors_ptr = (uint64_t)(uintptr_t)&o->connector;
		sc.count_connectors = 1;
		sc.crtc_id = o->crtc;
		sc.fb_id = d->fb_id;
		sc.mode_valid = 1;
		sc.mode = o->mode;
		if ((rc = xioctl(p->fd, DRM_IOCTL_MODE_SETCRTC, &sc)))
			return vt_errf(err, rc, "backdrop drm %s: SETCRTC for %s: %s", p->path,
				       bd->mon[m].name, strerror(-rc));
		o->crtc_set = true;
		t = bd_now_ns() + o->period_ns;
	} else {
		struct drm_mode_crtc_page_flip pf = {0};
		pf.crtc_id = o->crtc;
		pf.fb_id = d->fb_id;
		pf.flags = DRM_MODE_PAGE_FLIP_EVENT;
		pf.user_data = o->crtc;
		if ((rc = xioctl(p->fd, DRM_IOCTL_MODE_PAGE_FLIP, &pf)))
			return vt_errf(err, rc, "backdrop drm %s: page flip on %s: %s", p->path,
				       bd->mon[m].name, strerror(-rc));
		if ((rc = wait_flip(p, o->crtc, &t, err)))
			return rc;
	}
	o->front = back;
	/* the vblank that scanned the new frame out, plus the panel's own latency */
	bd->visible_at_ns[m] = bd->lit_at_ns[m] = t + bd->latency_ns[m];
	return 0;
}

const struct bd_ops bd_drm_ops = {
	.name = "drm",
	.open = drm_open,
	.close = drm_close,
	.publish = drm_publish,
};
