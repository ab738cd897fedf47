/*
 * lights — the overhead light array: DMX channels set over USB, behind a
 * table of operations chosen by name ("udmx": drivers/lights_udmx.c, the
 * uDMX vendor control requests through libusb; drivers/lights-udmx.md).
 *
 * The driver keeps the level it last set on every channel. When the device
 * vanishes (unplugged: LIBUSB_ERROR_NO_DEVICE) the call fails with
 * -ENODEV; the next call re-enumerates, reopens and first restores every
 * channel it knows (a replugged interface powers up dark), then applies the
 * new values. Every transfer is bounded by the handle's timeout.
 *
 * libusb is initialised in lights_open(), so scannerd forks its workers
 * before opening the lights (scannerd_main.c). Not thread-safe: one owner.
 */
#ifndef VT_LIGHTS_H
#define VT_LIGHTS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"

#define LIGHTS_CHANNELS 512

struct lights_status {
	bool connected;
	unsigned long transfers;  /* control transfers that succeeded */
	unsigned long errors;     /* transfers that failed */
	unsigned long reopens;    /* the device was found again after a loss */
};

/* An open light array: opaque (its fields are the backends', drivers/lights_backend.h). */
struct lights;

/* The counters as of the last call (borrowed while l is open). */
const struct lights_status *lights_get_status(const struct lights *l);



/*
 * Open backend `driver` for the device vid:pid. A device that is not there
 * yet is not an error: *out comes back disconnected (and rc -ENODEV) and
 * the next call looks again. Caller owns *out; free with lights_close().
 */
int lights_open(const char *driver, unsigned vid, unsigned pid, int timeout_ms,
		struct lights **out, struct vt_err *err);
void lights_close(struct lights *l);

/* Set one DMX channel (1..512) to value. */
int lights_set(struct lights *l, int channel, uint8_t value, struct vt_err *err);
/* Set channels[i] to values[i] for i < n, in as few transfers as the backend allows. */
int lights_set_many(struct lights *l, const int *channels, const uint8_t *values, size_t n,
		    struct vt_err *err);
/* Every channel set so far to 0. */
int lights_all_off(struct lights *l, struct vt_err *err);
/* Try to (re)connect now: 0 if the device is there. */
int lights_probe(struct lights *l, struct vt_err *err);


#endif
