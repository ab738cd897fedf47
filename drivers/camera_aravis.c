/*
 * camera_aravis — the camera backend for GenICam cameras through Aravis 0.8.
 *
 * GErrors are converted here and go no further. One stream per camera with
 * a few buffers; frames are collected with arv_stream_timeout_pop_buffer and
 * their status checked (missing packets, timeout, size mismatch -> a damaged
 * frame, re-triggered by cam_capture_all); the stream socket has room for a
 * whole frame's packets (gv_stream_room). Stale frames (a late answer to an
 * earlier trigger) are drained before each trigger. The device's
 * "control-lost" signal (heartbeat failed) marks the camera as vanished.
 */
#include "drivers/camera_backend.h"
#include "lib/monoclock.h"

#include <errno.h>
#include <math.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>

#include <arv.h>

#include "lib/log.h"

#define N_BUFFERS 4

struct arvcam {
	ArvCamera *cam;
	ArvStream *stream;
	size_t payload;
	ArvPixelFormat format;
	gulong lost_handler;
	atomic_int control_lost;
	float *raw;             /* w x h workspace for Bayer frames */
	bool warned_absent;
	bool host_clock;        /* frames stamped with the host's wall clock (Aravis's fake camera) */
};

static int gerr(struct camera *c, GError *ge, int code, const char *what, struct vt_err *err)
{
	int rc = vt_errf(err, code, "camera %s (%d): %s: %s", c->rig.serial, c->index, what,
			 ge && ge->message ? ge->message : "failed");
	if (ge)
		g_error_free(ge);
	return rc;
}

static void on_control_lost(ArvGvDevice *dev, gpointer user)
{
	struct arvcam *a = user;

	(void)dev;
	atomic_store(&a->control_lost, 1);
}

/* net.core.rmem_max (bytes), or -1 if it cannot be read */
static long rmem_max(void)
{
	FILE *f = fopen("/proc/sys/net/core/rmem_max", "r");
	long v = -1;

	if (f) {
		if (fscanf(f, "%ld", &v) != 1)
			v = -1;
		fclose(f);
	}
	return v;
}

/*
 * A GigE frame reaches the stream's UDP socket as one burst of packets
 * (640x480 RGB8: ~640 of them) that the socket holds until Aravis's stream
 * thread reads them. Aravis leaves the socket at net.core.rmem_default
 * (208 KiB: a fifth of such a frame), so whenever that thread was not
 * running during the burst (a busy host: at load ~13 on 2 cores every
 * 640x480 frame) the rest of the frame was dropped by the kernel, and with
 * no packet resend (the simulator's cameras have none, real ones may not
 * catch up) the frame ended "damaged" (buffer status timeout) however
 * often it was re-triggered. Room for two frames (the kernel doubles it for
 * its bookkeeping; it caps it at net.core.rmem_max, so a short one is named).
 * Aravis enlarges the socket only when a frame's first packet arrives, too
 * late for that frame: every stream's first 640x480 frame lost 585 of its
 * 640 packets (UDP RcvbufErrors), a re-trigger after every (re)connect; so
 * the same size is set at once on the stream's socket, found among ours by
 * its port (set_stream_socket). Aravis's frame retention (100 ms) stays: a
 * frame that lost packets is given up soon and re-triggered. (A quarter of
 * frame_timeout_ms made each such frame wait 15 s at frame_timeout_ms =
 * 60000 for packets that never come.)
 */
/* SO_RCVBUF = size on our UDP socket bound to port (the stream's); false if none found */
static bool set_stream_socket(guint16 port, int size)
{
	struct rlimit rl;
	int n = 65536;

	if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur < 65536)
		n = (int)rl.rlim_cur;

	for (int fd = 0; fd < n; fd++) {
		struct sockaddr_in sa;
		socklen_t len = sizeof(sa);
		int type = 0;
		socklen_t tl = sizeof(type);
		if (getsockname(fd, (struct sockaddr *)&sa, &len) || sa.sin_family != AF_INET ||
		    ntohs(sa.sin_port) != port ||
		    getsockopt(fd, SOL_SOCKET, SO_TYPE, &type, &tl) || type != SOCK_DGRAM)
			continue;
		return setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &size, sizeof(size)) == 0;
	}
	return false;
}

static void gv_stream_room(struct camera *c, struct arvcam *a)
{
	static atomic_int warned;
	long need = a->payload > (size_t)INT32_MAX / 2 ? INT32_MAX : (long)(2 * a->payload);
	long want = need > 1L << 20 ? need : 1L << 20; /* never below the usual default */
	long max = rmem_max();

	g_object_set(a->stream, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_FIXED,
		     "socket-buffer-size", (gint)want, NULL);
	if (!set_stream_socket(arv_gv_stream_get_port(ARV_GV_STREAM(a->stream)), (int)want))
		vt_debug("camera", "%s (%d): the stream's socket not found; Aravis sizes it at the "
			 "first frame", c->rig.serial, c->index);
	if (max >= 0 && max < need && !atomic_exchange(&warned, 1))
		vt_warn("camera", "%s (%d): net.core.rmem_max is %ld bytes, below the %ld a "
			"frame's packets need in the stream socket: frames may lose packets on "
			"a busy host (sysctl -w net.core.rmem_max=%ld)", c->rig.serial, c->index,
			max, need, need);
}

static void release(struct camera *c)
{
	struct arvcam *a = c->priv;

	if (!a)
		return;
	if (a->cam) {
		GError *ge = NULL;
		arv_camera_stop_acquisition(a->cam, &ge);
		if (ge)
			g_error_free(ge);
	}
	if (a->stream) {
		g_object_unref(a->stream);
		a->stream = NULL;
	}
	if (a->cam) {
		ArvDevice *dev = arv_camera_get_device(a->cam);
		if (a->lost_handler && dev)
			g_signal_handler_disconnect(dev, a->lost_handler);
		a->lost_handler = 0;
		g_object_unref(a->cam);
		a->cam = NULL;
	}
	c->st.connected = false;
}

static const char *lookup(const char *serial)
{
	unsigned n = arv_get_n_devices();

	for (unsigned i = 0; i < n; i++) {
		const char *s = arv_get_device_serial_nbr(i);
		if (s && !strcmp(s, serial))
			return arv_get_device_id(i);
	}
	return NULL;
}

/*
 * Discovery broadcasts and waits for answers, so the device list is refreshed
 * only when the serial is not in it, and at most twice a second (six cameras
 * opened together cost one discovery).
 */
static const char *find_device(const char *serial)
{
	static gint64 last_update_us;
	const char *id = last_update_us ? lookup(serial) : NULL;
	gint64 now = g_get_monotonic_time();

	if (id)
		return id;
	if (last_update_us && now - last_update_us < 500000)
		return NULL;
	arv_update_device_list();
	last_update_us = g_get_monotonic_time();
	return lookup(serial);
}

static int av_open(struct camera *c, struct vt_err *err)
{
	struct arvcam *a = c->priv;
	GError *ge = NULL;
	const char *id;

	if (!a) {
		a = calloc(1, sizeof(*a));
		if (!a)
			return vt_errf(err, -ENOMEM, "camera: out of memory");
		c->priv = a;
	}
	release(c);
	id = find_device(c->rig.serial);
	if (!id) {
		if (!a->warned_absent)
			vt_warn("camera", "%s (%d): not found on any interface", c->rig.serial,
				c->index);
		a->warned_absent = true;
		return vt_errf(err, -ENODEV, "camera %s (%d): not found", c->rig.serial, c->index);
	}
	a->cam = arv_camera_new(id, &ge);
	if (!a->cam)
		return gerr(c, ge, -ENODEV, "open", err);
	/*
	 * A GigE camera keeps the control session of a controller that died
	 * (e.g. scannerd killed) until its heartbeat timeout expires; until then
	 * we could only watch, and frames would go to the dead session's port.
	 */
	if (arv_camera_is_gv_device(a->cam)) {
		ArvGvDevice *gv = ARV_GV_DEVICE(arv_camera_get_device(a->cam));
		if (!arv_gv_device_is_controller(gv) && !arv_gv_device_take_control(gv, &ge)) {
			int rc = gerr(c, ge, -ENODEV,
				      "control is held by another session (its heartbeat has not "
				      "expired yet; retrying)", err);
			release(c);
			return rc;
		}
		/*
		 * A controller that died mid-acquisition left the camera acquiring.
		 * Stop that first: a camera that takes over the stream settings only
		 * when acquisition (re)starts (Aravis's fake camera, when its control
		 * changed hands within one packet) kept sending to the dead session's
		 * port, and the first frame timed out (retry_max frame timeouts, then
		 * a pause and a reconnect) after every kill -9 of scannerd.
		 */
		arv_camera_stop_acquisition(a->cam, &ge);
		g_clear_error(&ge);
	}
	{
		/* colour first: Bayer sensors as BayerRG, others as RGB8, then mono */
		static const ArvPixelFormat bayer[] = {ARV_PIXEL_FORMAT_BAYER_RG_16,
						       ARV_PIXEL_FORMAT_BAYER_RG_8, 0};
		static const ArvPixelFormat colour[] = {ARV_PIXEL_FORMAT_RGB_8_PACKED,
							ARV_PIXEL_FORMAT_MONO_16,
							ARV_PIXEL_FORMAT_MONO_8, 0};
		const ArvPixelFormat *f = c->rig.bayer ? bayer : colour;
		for (; *f; f++) {
			arv_camera_set_pixel_format(a->cam, *f, &ge);
			if (!ge)
				break;
			g_clear_error(&ge);
		}
		if (!*f) {
			int rc = vt_errf(err, -VT_EDEVICE,
					 "camera %s (%d): no usable pixel format (or another "
					 "controller still holds the camera)",
					 c->rig.serial, c->index);
			release(c);
			return rc;
		}
	}
	a->format = arv_camera_get_pixel_format(a->cam, &ge);
	if (ge) {
		release(c);
		return gerr(c, ge, -VT_EDEVICE, "reading the pixel format", err);
	}
	{
		int fb = (a->format == ARV_PIXEL_FORMAT_MONO_16 || a->format == ARV_PIXEL_FORMAT_BAYER_RG_16) ? 16 : 8;
		c->dn_step = c->rig.bits > fb ? ldexp(1.0, c->rig.bits - fb) : 1; /* convert()'s scale */
	}
	arv_camera_set_region(a->cam, 0, 0, (gint)c->rig.width, (gint)c->rig.height, &ge);
	if (!ge && arv_camera_is_gain_available(a->cam, NULL))
		arv_camera_set_gain(a->cam, c->gain_db, &ge);
	if (!ge)
		arv_camera_set_acquisition_mode(a->cam, ARV_ACQUISITION_MODE_CONTINUOUS, &ge);
	if (!ge)
		arv_camera_set_trigger(a->cam, "Software", &ge);
	if (ge) {
		release(c);
		return gerr(c, ge, -VT_EDEVICE, "configuring ROI, gain and software trigger", err);
	}
	{
		gint x, y, w, h;
		arv_camera_get_region(a->cam, &x, &y, &w, &h, NULL);
		if ((size_t)w != c->rig.width || (size_t)h != c->rig.height) {
			release(c);
			return vt_errf(err, -VT_ECONFIG,
				       "camera %s (%d): ROI is %dx%d, the rig says %zux%zu",
				       c->rig.serial, c->index, w, h, c->rig.width, c->rig.height);
		}
	}
	a->payload = arv_camera_get_payload(a->cam, &ge);
	/*
	 * Aravis receives GigE streams on a TPACKET_V3 packet socket where it
	 * can; that ring hands a block over when it is full or after its 5 ms
	 * retire timeout, so every triggered frame (the last, partial block)
	 * came up to 5 ms late. Triggered captures want the frame at once: a
	 * plain UDP socket, woken per packet.
	 */
	if (!ge && arv_camera_is_gv_device(a->cam))
		arv_camera_gv_set_stream_options(a->cam, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
	if (!ge)
		a->stream = arv_camera_create_stream(a->cam, NULL, NULL, &ge);
	if (!a->stream) {
		release(c);
		return gerr(c, ge, -VT_EDEVICE, "creating the stream", err);
	}
	if (ARV_IS_GV_STREAM(a->stream))
		gv_stream_room(c, a);
	for (int i = 0; i < N_BUFFERS; i++)
		arv_stream_push_buffer(a->stream, arv_buffer_new(a->payload, NULL));
	if (arv_camera_is_gv_device(a->cam)) {
		ArvDevice *dev = arv_camera_get_device(a->cam);
		atomic_store(&a->control_lost, 0);
		a->lost_handler =
			g_signal_connect(dev, "control-lost", G_CALLBACK(on_control_lost), a);
	}
	arv_camera_start_acquisition(a->cam, &ge);
	if (ge) {
		release(c);
		return gerr(c, ge, -VT_EDEVICE, "starting acquisition", err);
	}
	free(a->raw);
	a->raw = NULL;
	if (c->rig.bayer) {
		a->raw = malloc(c->rig.width * c->rig.height * sizeof(float));
		if (!a->raw) {
			release(c);
			return vt_errf(err, -ENOMEM, "camera %s: out of memory", c->rig.serial);
		}
	}
	{
		/* Aravis's fake cameras (the simulator's) stamp frames with the host's wall clock */
		const char *vendor = arv_camera_get_vendor_name(a->cam, NULL);
		const char *model = arv_camera_get_model_name(a->cam, NULL);
		a->host_clock = vendor && model && !strcmp(vendor, "Aravis") && !strcmp(model, "Fake");
	}
	a->warned_absent = false;
	c->st.connected = true;
	return 0;
}

static void av_close(struct camera *c)
{
	struct arvcam *a = c->priv;

	if (!a)
		return;
	release(c);
	free(a->raw);
	free(a);
	c->priv = NULL;
}

static int lost(struct camera *c, struct vt_err *err)
{
	release(c);
	return vt_errf(err, -ENODEV, "camera %s (%d): lost (control or heartbeat)",
		       c->rig.serial, c->index);
}

static int av_set_exposure(struct camera *c, double us, struct vt_err *err)
{
	struct arvcam *a = c->priv;
	GError *ge = NULL;

	if (!a || !a->cam)
		return vt_errf(err, -ENODEV, "camera %s: not connected", c->rig.serial);
	if (atomic_load(&a->control_lost))
		return lost(c, err);
	arv_camera_set_exposure_time(a->cam, us, &ge);
	if (ge) {
		int rc = gerr(c, ge, -VT_EDEVICE, "setting the exposure", err);
		release(c);
		return rc == -VT_EDEVICE ? -ENODEV : rc;
	}
	return 0;
}

/* What it applied (its own step: the fake cameras' register holds whole µs). */
static int av_read_exposure(struct camera *c, double *applied_us, struct vt_err *err)
{
	struct arvcam *a = c->priv;
	GError *ge = NULL;

	if (!a || !a->cam)
		return vt_errf(err, -ENODEV, "camera %s: not connected", c->rig.serial);
	double got = arv_camera_get_exposure_time(a->cam, &ge);
	if (ge) {
		g_clear_error(&ge);
		return 0; /* cannot tell: *applied_us stays the request */
	}
	if (got > 0 && isfinite(got))
		*applied_us = got;
	return 0;
}

static int av_trigger(struct camera *c, struct vt_err *err)
{
	struct arvcam *a = c->priv;
	ArvBuffer *b;
	GError *ge = NULL;

	if (!a || !a->cam)
		return vt_errf(err, -ENODEV, "camera %s: not connected", c->rig.serial);
	if (atomic_load(&a->control_lost))
		return lost(c, err);
	/* drop late frames of earlier triggers */
	while ((b = arv_stream_try_pop_buffer(a->stream)) != NULL)
		arv_stream_push_buffer(a->stream, b);
	arv_camera_software_trigger(a->cam, &ge);
	if (ge) {
		gerr(c, ge, -ENODEV, "software trigger", err);
		release(c);
		return -ENODEV;
	}
	return 0;
}

/*
 * Frames carry `container` bits per sample; the sensor has rig.bits. Samples
 * go back to the sensor's DN scale: shifted up (with half the dropped step
 * added back, the unbiased value) when the format has fewer bits, shifted
 * down when the sensor's bits are left-aligned in a wider container.
 */
static int convert(struct camera *c, ArvBuffer *b, struct vt_image *dn, struct vt_err *err)
{
	struct arvcam *a = c->priv;
	size_t size = 0, n = c->rig.width * c->rig.height;
	const unsigned char *data = arv_buffer_get_data(b, &size);
	ArvPixelFormat f = arv_buffer_get_image_pixel_format(b);
	bool rgb = f == ARV_PIXEL_FORMAT_RGB_8_PACKED;
	bool bayer = f == ARV_PIXEL_FORMAT_BAYER_RG_8 || f == ARV_PIXEL_FORMAT_BAYER_RG_16;
	bool mono = f == ARV_PIXEL_FORMAT_MONO_8 || f == ARV_PIXEL_FORMAT_MONO_16;
	int container = (f == ARV_PIXEL_FORMAT_MONO_16 || f == ARV_PIXEL_FORMAT_BAYER_RG_16) ? 16 : 8;
	size_t bytes = n * (rgb ? 3 : container / 8);
	double scale = ldexp(1.0, c->rig.bits - container);
	double offset = c->rig.bits > container ? (scale - 1) / 2 : 0;

	if (!rgb && !bayer && !mono)
		return vt_errf(err, -VT_ECONFIG, "camera %s: pixel format 0x%08x not supported",
			       c->rig.serial, (unsigned)f);
	if ((size_t)arv_buffer_get_image_width(b) != c->rig.width ||
	    (size_t)arv_buffer_get_image_height(b) != c->rig.height || !data || size < bytes)
		return vt_errf(err, -VT_EDEVICE, "camera %s: frame %dx%d (%zu bytes), expected %zux%zu",
			       c->rig.serial, arv_buffer_get_image_width(b),
			       arv_buffer_get_image_height(b), size, c->rig.width, c->rig.height);
	if (bayer && !a->raw)
		return vt_errf(err, -VT_ECONFIG, "camera %s: Bayer frames but the rig says mono",
			       c->rig.serial);
	for (size_t i = 0; i < n; i++) {
		if (rgb) {
			for (int k = 0; k < 3; k++)
				dn->data[3 * i + k] = (float)(data[3 * i + k] * scale + offset);
			continue;
		}
		double v = container == 16 ? (double)(data[2 * i] | data[2 * i + 1] << 8)
					   : (double)data[i];
		float d = (float)(v * scale + offset);
		if (bayer)
			a->raw[i] = d;
		else
			dn->data[3 * i] = dn->data[3 * i + 1] = dn->data[3 * i + 2] = d;
	}
	if (bayer)
		cam_demosaic_rggb(a->raw, c->rig.width, c->rig.height, dn->data);
	return 0;
}

static int av_wait(struct camera *c, int timeout_ms, struct vt_image *dn, struct vt_err *err)
{
	struct arvcam *a = c->priv;
	ArvBuffer *b;
	ArvBufferStatus st;
	int rc;

	if (!a || !a->cam)
		return vt_errf(err, -ENODEV, "camera %s: not connected", c->rig.serial);
	b = arv_stream_timeout_pop_buffer(a->stream, (guint64)timeout_ms * 1000);
	if (!b) {
		if (atomic_load(&a->control_lost))
			return lost(c, err);
		return vt_errf(err, -VT_ETIMEOUT, "camera %s (%d): frame timeout after %d ms",
			       c->rig.serial, c->index, timeout_ms);
	}
	st = arv_buffer_get_status(b);
	if (st != ARV_BUFFER_STATUS_SUCCESS) {
		arv_stream_push_buffer(a->stream, b);
		return vt_errf(err, st == ARV_BUFFER_STATUS_TIMEOUT ? -VT_ETIMEOUT : -VT_EDEVICE,
			       "camera %s (%d): damaged frame (buffer status %d%s)", c->rig.serial,
			       c->index, (int)st,
			       st == ARV_BUFFER_STATUS_MISSING_PACKETS ? ", missing packets" : "");
	}
	rc = convert(c, b, dn, err);
	c->st.last_start_ns = a->host_clock ? mono_from_realtime_ns(arv_buffer_get_timestamp(b)) : 0;
	arv_stream_push_buffer(a->stream, b);
	return rc;
}

const struct cam_ops cam_aravis_ops = {
	.name = "aravis",
	.open = av_open,
	.close = av_close,
	.set_exposure = av_set_exposure,
	.read_exposure = av_read_exposure,
	.trigger = av_trigger,
	.wait = av_wait,
};
