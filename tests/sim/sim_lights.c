#include "tests/sim/sim_lights.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <sys/ioctl.h>
#include <linux/usbdevice_fs.h>
#include <umockdev.h>

#include "lib/log.h"
#include "lib/monoclock.h"

#define BUSNUM 1
#define MAX_PENDING 64

struct pending {
	UMockdevIoctlData *urb;     /* the client's struct usbdevfs_urb (ref held) */
	UMockdevIoctlData *buf;     /* its buffer (ref held) */
	UMockdevIoctlClient *client; /* whose it is (ref held): only it reaps it */
	int status, actual;
	bool out_of_order_gone;
};

struct simlight {
	UMockdevTestbed *tb;
	UMockdevIoctlBase *handler;
	char *root;
	double time_scale;
	struct rig_light lights[RIG_MAX_LIGHTS];
	size_t n_lights;
	unsigned vid, pid;

	pthread_mutex_t lock;       /* everything below */
	uint8_t chan[SIMLIGHT_CHANNELS];
	/* per light: output at t0 and the value aimed at */
	double out0[RIG_MAX_LIGHTS];
	double aim[RIG_MAX_LIGHTS];
	uint64_t t0[RIG_MAX_LIGHTS];
	bool plugged;
	int devnum;                 /* current device address */
	char syspath[256];
	char devnode[64];
	char attached[16][64];      /* every devnode the handler was attached to */
	int n_attached;
	struct pending pend[MAX_PENDING];
	int n_pend;
	uint64_t transfers;
};

#define PRELOAD_LIB "libumockdev-preload.so.0"

bool simlight_preloaded(void)
{
	const char *p = getenv("LD_PRELOAD");
	return p && strstr(p, PRELOAD_LIB);
}

int simlight_preload_reexec(char **argv)
{
	char buf[4096];
	const char *p = getenv("LD_PRELOAD"), *a = getenv("ASAN_OPTIONS");

	if (simlight_preloaded())
		return 0;
	snprintf(buf, sizeof(buf), "%s%s%s", PRELOAD_LIB, p && *p ? ":" : "", p ? p : "");
	setenv("LD_PRELOAD", buf, 1);
	snprintf(buf, sizeof(buf), "%s%sverify_asan_link_order=0", a ? a : "", a && *a ? ":" : "");
	setenv("ASAN_OPTIONS", buf, 1);
	execv("/proc/self/exe", argv);
	return -errno;
}

/* uDMX (anyma.ch, V-USB firmware): low speed, control endpoint only. */
static size_t device_descriptor(const struct simlight *l, uint8_t *d)
{
	const uint8_t dev[18] = { 18, 1, 0x10, 0x01, 0, 0, 0, 8,
				  (uint8_t)l->vid, (uint8_t)(l->vid >> 8),
				  (uint8_t)l->pid, (uint8_t)(l->pid >> 8),
				  0x04, 0x01, 1, 2, 0, 1 };
	memcpy(d, dev, sizeof(dev));
	return sizeof(dev);
}

static size_t config_descriptor(uint8_t *d)
{
	const uint8_t cfg[18] = { 9, 2, 18, 0, 1, 1, 0, 0x80, 50,
				  9, 4, 0, 0, 0, 0xff, 0, 0, 0 };
	memcpy(d, cfg, sizeof(cfg));
	return sizeof(cfg);
}

static size_t string_descriptor(int index, uint8_t *d, size_t max)
{
	const char *s = index == 1 ? "www.anyma.ch" : index == 2 ? "uDMX" : NULL;
	if (index == 0) {
		const uint8_t lang[4] = { 4, 3, 0x09, 0x04 };
		memcpy(d, lang, 4);
		return 4;
	}
	if (!s)
		return 0;
	size_t n = strlen(s), len = 2 + 2 * n;
	if (len > max)
		len = max & ~(size_t)1;
	d[0] = (uint8_t)(2 + 2 * n);
	d[1] = 3;
	for (size_t i = 0; 2 + 2 * i + 1 < len; i++) {
		d[2 + 2 * i] = (uint8_t)s[i];
		d[3 + 2 * i] = 0;
	}
	return len;
}

static double output_at(const struct simlight *l, size_t i, uint64_t t)
{
	double aim = l->aim[i], o0 = l->out0[i];
	if (aim <= o0)
		return aim;
	double warm_ns = l->lights[i].warmup_ms * 1e6 * l->time_scale;
	if (warm_ns <= 0)
		return aim;
	double o = o0 + (double)(t - l->t0[i]) / warm_ns;
	return o < aim ? o : aim;
}

/* A channel changed (lock held): restart the lamps listening on it. */
static void channel_set(struct simlight *l, int ch0, uint8_t v, uint64_t t)
{
	if (ch0 < 0 || ch0 >= SIMLIGHT_CHANNELS)
		return;
	l->chan[ch0] = v;
	for (size_t i = 0; i < l->n_lights; i++) {
		if (l->lights[i].channel - 1 != ch0)
			continue;
		l->out0[i] = output_at(l, i, t);
		l->aim[i] = v / 255.0;
		l->t0[i] = t;
	}
}

/*
 * One control transfer: setup packet + data in buf (len bytes). Returns the
 * status (0 or -errno) and the data length transferred in *actual.
 */
static int control(struct simlight *l, uint8_t *buf, int len, int *actual)
{
	if (len < 8)
		return -EINVAL;
	uint8_t type = buf[0], req = buf[1];
	int wValue = buf[2] | buf[3] << 8, wIndex = buf[4] | buf[5] << 8;
	int wLength = buf[6] | buf[7] << 8;
	uint8_t *data = buf + 8;
	int room = len - 8;
	uint64_t t = mono_ns();

	*actual = 0;
	if (wLength > room)
		return -EOVERFLOW;
	l->transfers++;
	if (type == 0x80 && req == 6) { /* GET_DESCRIPTOR */
		uint8_t d[256];
		size_t n = 0;
		int dt = wValue >> 8;
		if (dt == 1)
			n = device_descriptor(l, d);
		else if (dt == 2)
			n = config_descriptor(d);
		else if (dt == 3)
			n = string_descriptor(wValue & 0xff, d, sizeof(d));
		if (!n)
			return -EPIPE; /* stall */
		if ((int)n > wLength)
			n = (size_t)wLength;
		memcpy(data, d, n);
		*actual = (int)n;
		return 0;
	}
	if (type == 0x80 && req == 0) { /* GET_STATUS */
		if (wLength < 2)
			return -EPIPE;
		data[0] = data[1] = 0;
		*actual = 2;
		return 0;
	}
	if (type == 0x00 && (req == 9 || req == 3 || req == 1)) /* SET_CONFIG/FEATURE */
		return 0;
	if (type == 0x40 && req == UDMX_SET_CHANNEL) {
		if (wIndex >= SIMLIGHT_CHANNELS || wValue > 255)
			return -EPIPE;
		channel_set(l, wIndex, (uint8_t)wValue, t);
		return 0;
	}
	if (type == 0x40 && req == UDMX_SET_RANGE) {
		/* count in wValue, first channel in wIndex, wLength bytes of values */
		if (wValue > wLength || wIndex + wValue > SIMLIGHT_CHANNELS)
			return -EPIPE;
		for (int i = 0; i < wValue; i++)
			channel_set(l, wIndex + i, data[i], t);
		*actual = wLength;
		return 0;
	}
	return -EPIPE; /* the firmware stalls anything else */
}

static void pending_drop(struct pending *p)
{
	umockdev_ioctl_data_unref(p->buf);
	umockdev_ioctl_data_unref(p->urb);
	g_object_unref(p->client);
}

static bool node_is_current(struct simlight *l, const char *node)
{
	return l->plugged && node && !strcmp(node, l->devnode);
}

static gboolean handle_ioctl(UMockdevIoctlBase *handler, UMockdevIoctlClient *client,
			     gpointer user)
{
	struct simlight *l = user;
	gulong request = umockdev_ioctl_client_get_request(client);
	UMockdevIoctlData *arg = umockdev_ioctl_client_get_arg(client);
	const char *node = umockdev_ioctl_client_get_devnode(client);
	gboolean handled = TRUE;

	(void)handler;
	pthread_mutex_lock(&l->lock);
	bool alive = node_is_current(l, node);
	switch (request) {
	case USBDEVFS_GET_CAPABILITIES: {
		UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(guint32), NULL);
		if (!d) {
			umockdev_ioctl_client_complete(client, -1, EFAULT);
			break;
		}
		guint32 caps = USBDEVFS_CAP_NO_PACKET_SIZE_LIM | USBDEVFS_CAP_REAP_AFTER_DISCONNECT |
			       USBDEVFS_CAP_ZERO_PACKET;
		memcpy(d->data, &caps, sizeof(caps));
		umockdev_ioctl_data_unref(d);
		umockdev_ioctl_client_complete(client, 0, 0);
		break;
	}
	case USBDEVFS_CLAIMINTERFACE:
	case USBDEVFS_RELEASEINTERFACE:
	case USBDEVFS_CLEAR_HALT:
	case USBDEVFS_RESETEP:
	case USBDEVFS_SETCONFIGURATION:
	case USBDEVFS_RESET:
		if (alive)
			umockdev_ioctl_client_complete(client, 0, 0);
		else
			umockdev_ioctl_client_complete(client, -1, ENODEV);
		break;
	case USBDEVFS_GETDRIVER:
	case USBDEVFS_IOCTL:
		umockdev_ioctl_client_complete(client, -1, alive ? ENODATA : ENODEV);
		break;
	case USBDEVFS_SUBMITURB: {
		if (!alive) {
			umockdev_ioctl_client_complete(client, -1, ENODEV);
			break;
		}
		UMockdevIoctlData *urb_d =
			umockdev_ioctl_data_resolve(arg, 0, sizeof(struct usbdevfs_urb), NULL);
		if (!urb_d) {
			umockdev_ioctl_client_complete(client, -1, EFAULT);
			break;
		}
		struct usbdevfs_urb *urb = (struct usbdevfs_urb *)urb_d->data;
		if (urb->type != USBDEVFS_URB_TYPE_CONTROL || urb->buffer_length < 8 ||
		    urb->buffer_length > 4096 || l->n_pend >= MAX_PENDING) {
			umockdev_ioctl_data_unref(urb_d);
			umockdev_ioctl_client_complete(client, -1, EINVAL);
			break;
		}
		UMockdevIoctlData *buf_d = umockdev_ioctl_data_resolve(
			urb_d, G_STRUCT_OFFSET(struct usbdevfs_urb, buffer),
			(gsize)urb->buffer_length, NULL);
		if (!buf_d) {
			umockdev_ioctl_data_unref(urb_d);
			umockdev_ioctl_client_complete(client, -1, EFAULT);
			break;
		}
		struct pending *p = &l->pend[l->n_pend++];
		p->urb = urb_d;
		p->buf = buf_d;
		p->client = g_object_ref(client);
		p->status = control(l, buf_d->data, urb->buffer_length, &p->actual);
		umockdev_ioctl_client_complete(client, 0, 0);
		break;
	}
	case USBDEVFS_REAPURB:
	case USBDEVFS_REAPURBNDELAY: {
		/* a process killed between submit and reap (scannerd under kill -9) leaves
		 * its URBs behind: handed to the next process, a pointer into the dead one's
		 * memory, its libusb waited for its own URB for ever. Each client reaps its
		 * own; a gone client's are dropped. */
		int k = 0, mine = -1;
		for (int i = 0; i < l->n_pend; i++) {
			struct pending *q = &l->pend[i];
			if (q->client != client && !umockdev_ioctl_client_get_connected(q->client)) {
				pending_drop(q);
				continue;
			}
			l->pend[k++] = *q;
		}
		l->n_pend = k;
		for (int i = 0; i < l->n_pend && mine < 0; i++)
			if (l->pend[i].client == client)
				mine = i;
		if (mine < 0) {
			umockdev_ioctl_client_complete(client, -1, alive ? EAGAIN : ENODEV);
			break;
		}
		struct pending p = l->pend[mine];
		memmove(l->pend + mine, l->pend + mine + 1,
			(size_t)(l->n_pend - mine - 1) * sizeof(l->pend[0]));
		l->n_pend--;
		struct usbdevfs_urb *urb = (struct usbdevfs_urb *)p.urb->data;
		urb->status = p.status;
		urb->actual_length = p.actual;
		UMockdevIoctlData *ptr = umockdev_ioctl_data_resolve(arg, 0, sizeof(gpointer), NULL);
		if (ptr) {
			umockdev_ioctl_data_set_ptr(ptr, 0, p.urb);
			umockdev_ioctl_data_unref(ptr);
			umockdev_ioctl_client_complete(client, 0, 0);
		} else {
			umockdev_ioctl_client_complete(client, -1, EFAULT);
		}
		pending_drop(&p);
		break;
	}
	case USBDEVFS_DISCARDURB:
		/* every URB completes at once: nothing is ever in flight to discard */
		umockdev_ioctl_client_complete(client, -1, EINVAL);
		break;
	default:
		handled = FALSE;
	}
	pthread_mutex_unlock(&l->lock);
	return handled;
}

static void hexcat(char *dst, size_t size, const uint8_t *b, size_t n)
{
	size_t k = strlen(dst);
	for (size_t i = 0; i < n && k + 3 < size; i++, k += 2)
		snprintf(dst + k, size - k, "%02x", b[i]);
}

/* Plug the device in at a new address (lock not held: umockdev calls back). */
static int plug(struct simlight *l, struct vt_err *err)
{
	char node[64], desc[256] = "", rec[2048];
	uint8_t d[64];
	GError *gerr = NULL;
	int devnum;

	pthread_mutex_lock(&l->lock);
	devnum = ++l->devnum;
	pthread_mutex_unlock(&l->lock);
	snprintf(node, sizeof(node), "/dev/bus/usb/%03d/%03d", BUSNUM, devnum);
	/* the handler first, so an open racing the "add" uevent already works */
	if (!umockdev_testbed_attach_ioctl(l->tb, node, l->handler, &gerr)) {
		int rc = vt_errf(err, -VT_ELIBRARY, "lights: umockdev attach_ioctl %s: %s", node,
				 gerr ? gerr->message : "?");
		g_clear_error(&gerr);
		return rc;
	}
	size_t n = device_descriptor(l, d);
	hexcat(desc, sizeof(desc), d, n);
	n = config_descriptor(d);
	hexcat(desc, sizeof(desc), d, n);
	snprintf(rec, sizeof(rec),
		 "P: /devices/pci0000:00/0000:00:14.0/usb%d/%d-1\n"
		 "N: bus/usb/%03d/%03d\n"
		 "E: SUBSYSTEM=usb\n"
		 "E: DEVTYPE=usb_device\n"
		 "E: DRIVER=usb\n"
		 "E: BUSNUM=%03d\n"
		 "E: DEVNUM=%03d\n"
		 "E: DEVNAME=/dev/bus/usb/%03d/%03d\n"
		 "E: PRODUCT=%x/%x/104\n"
		 "A: busnum=%d\\n\n"
		 "A: devnum=%d\\n\n"
		 "A: bConfigurationValue=1\\n\n"
		 "A: speed=1.5\\n\n"
		 "A: idVendor=%04x\\n\n"
		 "A: idProduct=%04x\\n\n"
		 "A: manufacturer=www.anyma.ch\\n\n"
		 "A: product=uDMX\\n\n"
		 "H: descriptors=%s\n",
		 BUSNUM, BUSNUM, BUSNUM, devnum, BUSNUM, devnum, BUSNUM, devnum, l->vid, l->pid,
		 BUSNUM, devnum, l->vid, l->pid, desc);
	if (!umockdev_testbed_add_from_string(l->tb, rec, &gerr)) {
		int rc = vt_errf(err, -VT_ELIBRARY, "lights: umockdev add device: %s",
				 gerr ? gerr->message : "?");
		g_clear_error(&gerr);
		return rc;
	}
	pthread_mutex_lock(&l->lock);
	snprintf(l->devnode, sizeof(l->devnode), "%s", node);
	snprintf(l->syspath, sizeof(l->syspath),
		 "/sys/devices/pci0000:00/0000:00:14.0/usb%d/%d-1", BUSNUM, BUSNUM);
	if (l->n_attached < 16)
		snprintf(l->attached[l->n_attached++], sizeof(l->attached[0]), "%s", node);
	memset(l->chan, 0, sizeof(l->chan));
	for (size_t i = 0; i < l->n_lights; i++)
		l->aim[i] = l->out0[i] = 0;
	l->plugged = true;
	pthread_mutex_unlock(&l->lock);
	return 0;
}

int simlight_start(const struct rig *rig, double time_scale, struct simlight **out,
		   struct vt_err *err)
{
	struct simlight *l;
	int rc;

	*out = NULL;
	if (!(time_scale > 0))
		return vt_errf(err, -VT_ECONFIG, "lights: bad time scale %g", time_scale);
	l = calloc(1, sizeof(*l));
	if (!l)
		return vt_errf(err, -ENOMEM, "lights: out of memory");
	pthread_mutex_init(&l->lock, NULL);
	l->time_scale = time_scale;
	l->n_lights = rig->n_lights < RIG_MAX_LIGHTS ? rig->n_lights : RIG_MAX_LIGHTS;
	memcpy(l->lights, rig->light, l->n_lights * sizeof(l->lights[0]));
	l->vid = rig->light_vid ? rig->light_vid : 0x16c0;
	l->pid = rig->light_pid ? rig->light_pid : 0x05dc;
	l->tb = umockdev_testbed_new();
	if (!l->tb) {
		free(l);
		return vt_errf(err, -VT_ELIBRARY, "lights: umockdev_testbed_new failed");
	}
	l->root = umockdev_testbed_get_root_dir(l->tb);
	l->handler = umockdev_ioctl_base_new();
	g_signal_connect(l->handler, "handle-ioctl", G_CALLBACK(handle_ioctl), l);
	rc = plug(l, err);
	if (rc) {
		simlight_stop(l);
		return rc;
	}
	*out = l;
	return 0;
}

void simlight_stop(struct simlight *l)
{
	if (!l)
		return;
	if (l->tb) {
		for (int i = 0; i < l->n_attached; i++)
			umockdev_testbed_detach_ioctl(l->tb, l->attached[i], NULL);
		umockdev_testbed_clear(l->tb);
	}
	for (int i = 0; i < l->n_pend; i++)
		pending_drop(&l->pend[i]);
	if (l->handler)
		g_object_unref(l->handler);
	if (l->tb)
		g_object_unref(l->tb); /* removes the testbed folder */
	g_free(l->root);
	pthread_mutex_destroy(&l->lock);
	free(l);
}

const char *simlight_testbed_dir(const struct simlight *l) { return l->root; }

const char *simlight_devnode(struct simlight *l, char *buf, size_t size)
{
	pthread_mutex_lock(&l->lock);
	snprintf(buf, size, "%s", l->devnode);
	pthread_mutex_unlock(&l->lock);
	return buf;
}

void simlight_levels(struct simlight *l, uint64_t t_ns, double *level, size_t n)
{
	pthread_mutex_lock(&l->lock);
	for (size_t i = 0; i < n; i++)
		level[i] = i < l->n_lights && l->plugged ? output_at(l, i, t_ns) : 0;
	pthread_mutex_unlock(&l->lock);
}

int simlight_channel(struct simlight *l, int channel)
{
	int v = 0;
	pthread_mutex_lock(&l->lock);
	if (channel >= 1 && channel <= SIMLIGHT_CHANNELS)
		v = l->chan[channel - 1];
	pthread_mutex_unlock(&l->lock);
	return v;
}

uint64_t simlight_transfers(struct simlight *l)
{
	pthread_mutex_lock(&l->lock);
	uint64_t n = l->transfers;
	pthread_mutex_unlock(&l->lock);
	return n;
}

bool simlight_plugged(struct simlight *l)
{
	pthread_mutex_lock(&l->lock);
	bool p = l->plugged;
	pthread_mutex_unlock(&l->lock);
	return p;
}

int simlight_unplug(struct simlight *l)
{
	char sys[256];
	pthread_mutex_lock(&l->lock);
	if (!l->plugged) {
		pthread_mutex_unlock(&l->lock);
		return 0;
	}
	l->plugged = false; /* lamps go dark with the interface */
	snprintf(sys, sizeof(sys), "%s", l->syspath);
	pthread_mutex_unlock(&l->lock);
	umockdev_testbed_uevent(l->tb, sys, "remove");
	umockdev_testbed_remove_device(l->tb, sys);
	vt_info("sim_lights", "uDMX unplugged");
	return 0;
}

int simlight_replug(struct simlight *l)
{
	if (simlight_plugged(l))
		return 0;
	int rc = plug(l, NULL);
	if (!rc)
		vt_info("sim_lights", "uDMX plugged in again");
	return rc;
}
