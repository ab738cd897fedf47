/*
 * error — vitrine's error codes and the caller-supplied error message.
 *
 * Every action in vitrine returns int: 0 on success or a negative code.
 * Codes are negative errno values (-ENOMEM, -EIO, ...) or negative VT_E*
 * values from the project range above VT_EBASE. vt_strerror() names either.
 *
 * Messages go into a struct vt_err that the caller owns (NULL is allowed
 * everywhere and means "just the code"). A message says what failed first,
 * then where: "rig etc/rig-sim.json: cameras[2].fx: must be > 0".
 */
#ifndef VT_ERROR_H
#define VT_ERROR_H

#include <stddef.h>

enum {
	VT_EBASE = 10000,
	VT_EFORMAT,   /* a file or message is not in the expected format */
	VT_ECORRUPT,  /* a checksum or structural check failed */
	VT_ERANGE,    /* a value is outside its documented bounds */
	VT_ECONFIG,   /* a config, rig, scene or plan field is wrong */
	VT_EDEVICE,   /* a device answered with an error */
	VT_ETIMEOUT,  /* a device or peer did not answer in time */
	VT_ENUMERIC,  /* a fit or decomposition failed numerically */
	VT_ELIBRARY,  /* a third-party library reported an error */
	VT_EMISSING,  /* a file, field or entry that must exist does not */
	VT_EUSAGE,    /* bad command-line usage */
	VT_EEND
};

struct vt_err {
	char msg[1024];
};

/* Name of a code (negative errno or -VT_E*). Never NULL. */
const char *vt_strerror(int code);

/*
 * Record a formatted message in err (if not NULL) and return code, so that
 * `return vt_errf(err, -VT_EFORMAT, "...", ...);` reads as one step.
 */
int vt_errf(struct vt_err *err, int code, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));

/* Prefix the message already in err with "prefix: " (context added on the way up). */
int vt_err_prefix(struct vt_err *err, int code, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));

/* The message, or the code's name when no message was set. */
const char *vt_err_msg(const struct vt_err *err, int code);

#endif
