#include "lib/error.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static const char *const names[] = {
	[VT_EFORMAT - VT_EBASE] = "bad format",
	[VT_ECORRUPT - VT_EBASE] = "corrupt data",
	[VT_ERANGE - VT_EBASE] = "value out of range",
	[VT_ECONFIG - VT_EBASE] = "bad configuration",
	[VT_EDEVICE - VT_EBASE] = "device error",
	[VT_ETIMEOUT - VT_EBASE] = "timed out",
	[VT_ENUMERIC - VT_EBASE] = "numerical failure",
	[VT_ELIBRARY - VT_EBASE] = "library error",
	[VT_EMISSING - VT_EBASE] = "missing",
	[VT_EUSAGE - VT_EBASE] = "usage error",
};

const char *vt_strerror(int code)
{
	int c = code < 0 ? -code : code;

	if (c == 0)
		return "success";
	if (c > VT_EBASE && c < VT_EEND)
		return names[c - VT_EBASE];
	return strerror(c);
}

int vt_errf(struct vt_err *err, int code, const char *fmt, ...)
{
	va_list ap;

	if (!err)
		return code;
	va_start(ap, fmt);
	vsnprintf(err->msg, sizeof(err->msg), fmt, ap);
	va_end(ap);
	return code;
}

int vt_err_prefix(struct vt_err *err, int code, const char *fmt, ...)
{
	char prefix[512], old[sizeof(err->msg)];
	va_list ap;

	if (!err)
		return code;
	va_start(ap, fmt);
	vsnprintf(prefix, sizeof(prefix), fmt, ap);
	va_end(ap);
	memcpy(old, err->msg, sizeof(old));
	old[sizeof(old) - 1] = 0;
	snprintf(err->msg, sizeof(err->msg), "%s: %s", prefix,
		 old[0] ? old : vt_strerror(code));
	return code;
}

const char *vt_err_msg(const struct vt_err *err, int code)
{
	if (err && err->msg[0])
		return err->msg;
	return vt_strerror(code);
}
