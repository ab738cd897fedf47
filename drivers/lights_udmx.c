/*
 * lights_udmx — the uDMX USB interface through libusb: vendor OUT control
 * requests (bmRequestType 0x40), bRequest 1 = one channel (value in wValue,
 * channel in wIndex), bRequest 2 = a range (count in wValue, first channel
 * in wIndex, values as data); wIndex 0 is DMX channel 1. LIBUSB_ERROR_*
 * codes are converted here; the device is found by vendor and product id.
 */
#include "drivers/lights_backend.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include <libusb.h>

#include "lib/log.h"

#define UDMX_SET_RANGE 2

struct udmx {
	libusb_context *ctx;
	libusb_device_handle *h;
	bool warned_absent;
};

static int usb_code(int e)
{
	switch (e) {
	case LIBUSB_ERROR_NO_DEVICE: return -ENODEV;
	case LIBUSB_ERROR_NOT_FOUND: return -ENODEV;
	case LIBUSB_ERROR_TIMEOUT: return -VT_ETIMEOUT;
	case LIBUSB_ERROR_ACCESS: return -EACCES;
	case LIBUSB_ERROR_NO_MEM: return -ENOMEM;
	case LIBUSB_ERROR_BUSY: return -EBUSY;
	case LIBUSB_ERROR_PIPE: return -VT_EDEVICE;
	default: return -EIO;
	}
}

static void udmx_drop(struct lights *l)
{
	struct udmx *u = l->priv;

	if (u && u->h) {
		libusb_close(u->h);
		u->h = NULL;
	}
	l->st.connected = false;
}

static int udmx_open(struct lights *l, struct vt_err *err)
{
	struct udmx *u = l->priv;
	libusb_device **list = NULL;
	ssize_t n;
	int rc = -ENODEV, found = 0;

	if (!u) {
		u = calloc(1, sizeof(*u));
		if (!u)
			return vt_errf(err, -ENOMEM, "lights: out of memory");
		l->priv = u;
		rc = libusb_init(&u->ctx);
		if (rc < 0) {
			u->ctx = NULL;
			return vt_errf(err, -VT_ELIBRARY, "lights: libusb_init: %s",
				       libusb_strerror((enum libusb_error)rc));
		}
	}
	if (!u->ctx) {
		rc = libusb_init(&u->ctx);
		if (rc < 0) {
			u->ctx = NULL;
			return vt_errf(err, -VT_ELIBRARY, "lights: libusb_init: %s",
				       libusb_strerror((enum libusb_error)rc));
		}
	}
	udmx_drop(l);
	n = libusb_get_device_list(u->ctx, &list);
	if (n < 0)
		return vt_errf(err, usb_code((int)n), "lights: listing USB devices: %s",
			       libusb_strerror((enum libusb_error)n));
	rc = -ENODEV;
	for (ssize_t i = 0; i < n; i++) {
		struct libusb_device_descriptor d;
		if (libusb_get_device_descriptor(list[i], &d) < 0)
			continue;
		if (d.idVendor != l->vid || d.idProduct != l->pid)
			continue;
		found++;
		int r = libusb_open(list[i], &u->h);
		if (r == 0) {
			rc = 0;
			break;
		}
		u->h = NULL;
		rc = usb_code(r);
	}
	libusb_free_device_list(list, 1);
	if (rc) {
		if (!u->warned_absent)
			vt_warn("lights", "device %04x:%04x %s", l->vid, l->pid,
				found ? "found but cannot be opened" : "not found");
		u->warned_absent = true;
		return vt_errf(err, rc, "lights: uDMX device %04x:%04x %s", l->vid, l->pid,
			       found ? "cannot be opened (permissions?)" : "is not connected");
	}
	u->warned_absent = false;
	l->st.connected = true;
	return 0;
}

static void udmx_close(struct lights *l)
{
	struct udmx *u = l->priv;

	if (!u)
		return;
	udmx_drop(l);
	if (u->ctx)
		libusb_exit(u->ctx);
	free(u);
	l->priv = NULL;
}

static int udmx_set_range(struct lights *l, int first, const uint8_t *values, size_t n,
			  struct vt_err *err)
{
	struct udmx *u = l->priv;
	unsigned char buf[LIGHTS_CHANNELS];
	int r;

	if (!u || !u->h)
		return vt_errf(err, -ENODEV, "lights: uDMX device %04x:%04x is not connected",
			       l->vid, l->pid);
	if (first < 1 || n == 0 || n > LIGHTS_CHANNELS || (size_t)first - 1 + n > LIGHTS_CHANNELS)
		return vt_errf(err, -VT_ERANGE, "lights: channels %d..%zu out of range", first,
			       (size_t)first + n - 1);
	memcpy(buf, values, n);
	r = libusb_control_transfer(u->h,
				    LIBUSB_REQUEST_TYPE_VENDOR | LIBUSB_RECIPIENT_DEVICE |
					    LIBUSB_ENDPOINT_OUT,
				    UDMX_SET_RANGE, (uint16_t)n, (uint16_t)(first - 1), buf,
				    (uint16_t)n, (unsigned)l->timeout_ms);
	if (r < 0) {
		int code = usb_code(r);
		l->st.errors++;
		if (code == -ENODEV || code == -EIO)
			udmx_drop(l); /* unplugged: reopen on the next call */
		return vt_errf(err, code, "lights: uDMX %04x:%04x: setting channels %d..%zu: %s",
			       l->vid, l->pid, first, (size_t)first + n - 1,
			       libusb_strerror((enum libusb_error)r));
	}
	if ((size_t)r != n) {
		l->st.errors++;
		return vt_errf(err, -VT_EDEVICE, "lights: uDMX took %d of %zu bytes", r, n);
	}
	l->st.transfers++;
	return 0;
}

const struct lights_ops lights_udmx_ops = {
	.name = "udmx",
	.open = udmx_open,
	.close = udmx_close,
	.set_range = udmx_set_range,
};
