/*
 * sim_lights — the simulated light array: a uDMX USB interface (VID:PID
 * 16c0:05dc by default) emulated with a umockdev testbed and an ioctl
 * handler, so that plain libusb in another process (scannerd) drives it under
 * LD_PRELOAD=libumockdev-preload.so.0 UMOCKDEV_DIR=<simlight_testbed_dir()>.
 * drivers/lights-udmx.md documents the protocol and the set-up.
 *
 * The handler implements the usbfs ioctls libusb issues for control transfers
 * (SUBMITURB, REAPURB, REAPURBNDELAY, DISCARDURB, GET_CAPABILITIES,
 * CLAIMINTERFACE, RELEASEINTERFACE, ...): standard GET_DESCRIPTOR requests
 * are answered from the device's descriptors; vendor OUT requests
 * (bmRequestType 0x40) bRequest 1 (set one channel: value in wValue, channel
 * in wIndex) and 2 (set a range: count in wValue, first channel in wIndex,
 * the values as data) set DMX channels (wIndex 0 = DMX channel 1).
 *
 * Lamps: rig light i listens on DMX channel light[i].channel; its output
 * follows the channel value (linear, 255 = full) with warm-up: rising, the
 * output climbs at full scale per warmup_ms (times the time scale); falling,
 * it follows at once.
 *
 * Unplug/replug (faults): unplug removes the device (udev "remove"), and any
 * transfer on a handle opened before fails with ENODEV (libusb:
 * LIBUSB_ERROR_NO_DEVICE); replug adds it again with a new device address
 * (udev "add"), channels at 0 as after power-up.
 * Workload: a few transfers per light change; all handling is on umockdev's
 * own worker thread.
 */
#ifndef VT_SIM_LIGHTS_H
#define VT_SIM_LIGHTS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/rig.h"

#define SIMLIGHT_CHANNELS 512
#define UDMX_SET_CHANNEL 1
#define UDMX_SET_RANGE 2

struct simlight;

/*
 * umockdev sends uevents (hotplug) through libudev, which must see the
 * testbed's /sys: the simulator itself has to run under the preload. Call
 * this first thing in main(): if LD_PRELOAD lacks libumockdev-preload.so.0 it
 * re-executes /proc/self/exe with it added (and ASAN_OPTIONS allowing a
 * preload before the sanitizer runtime), so it returns only when already
 * under the preload (0) or when the exec failed (negative errno). The
 * preload redirects only /sys and testbed-existing /dev paths, so shm
 * segments, ptys and sockets are unaffected.
 */
int simlight_preload_reexec(char **argv);
bool simlight_preloaded(void);

/*
 * Create the testbed (a temporary folder; this process's UMOCKDEV_DIR is set
 * to it, so call this before starting threads that read the environment),
 * attach the handler and plug the device in. Caller owns *out; simlight_stop()
 * removes everything.
 */
int simlight_start(const struct rig *rig, double time_scale, struct simlight **out,
		   struct vt_err *err);
void simlight_stop(struct simlight *l);

/* The testbed root, for UMOCKDEV_DIR (borrowed). */
const char *simlight_testbed_dir(const struct simlight *l);
/* The current device node, "/dev/bus/usb/001/002" (borrowed; changes on replug). */
const char *simlight_devnode(struct simlight *l, char *buf, size_t size);

/* Output of each rig light (0..1) at CLOCK_MONOTONIC t_ns, into level[0..n_lights). */
void simlight_levels(struct simlight *l, uint64_t t_ns, double *level, size_t n);
/* Value last set on DMX channel (1-based); 0 when out of range. */
int simlight_channel(struct simlight *l, int channel);
/* Control transfers handled since start (diagnostics and tests). */
uint64_t simlight_transfers(struct simlight *l);

/* Faults. */
int simlight_unplug(struct simlight *l);
int simlight_replug(struct simlight *l);
bool simlight_plugged(struct simlight *l);

#endif
