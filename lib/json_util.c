#include "lib/json_util.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int vtj_read_file(const char *file, size_t max, char **buf, size_t *len, struct vt_err *err)
{
	struct stat st;
	size_t got = 0;
	char *b;
	int fd, rc = 0;

	*buf = NULL;
	*len = 0;
	fd = open(file, O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
	if (fd < 0)
		return vt_errf(err, -errno, "%s: %s", file, strerror(errno));
	if (fstat(fd, &st) < 0) {
		rc = vt_errf(err, -errno, "%s: %s", file, strerror(errno));
		goto out_close;
	}
	if (!S_ISREG(st.st_mode)) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: not a regular file (%s)", file,
			     S_ISDIR(st.st_mode)    ? "a folder"
			     : S_ISFIFO(st.st_mode) ? "a FIFO"
			     : S_ISSOCK(st.st_mode) ? "a socket"
						    : "a device");
		goto out_close;
	}
	if ((uint64_t)st.st_size > max) {
		rc = vt_errf(err, -VT_ERANGE, "%s: %lld bytes, more than the %zu accepted", file,
			     (long long)st.st_size, max);
		goto out_close;
	}
	b = malloc((size_t)st.st_size + 1);
	if (!b) {
		rc = vt_errf(err, -ENOMEM, "%s: out of memory", file);
		goto out_close;
	}
	while (got < (size_t)st.st_size) {
		ssize_t r = read(fd, b + got, (size_t)st.st_size - got);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0) {
			rc = vt_errf(err, -errno, "%s: read: %s", file, strerror(errno));
			free(b);
			goto out_close;
		}
		if (r == 0)
			break; /* shrank while read: what is there */
		got += (size_t)r;
	}
	b[got] = 0;
	*buf = b;
	*len = got;
out_close:
	close(fd);
	return rc;
}

int vtj_load_bytes(const char *file, const char *buf, size_t len, json_t **out,
		   struct vt_err *err)
{
	json_error_t je;

	*out = json_loadb(buf, len, JSON_REJECT_DUPLICATES, &je);
	if (!*out) {
		/* jansson quotes the offending token ("... near 'root:x:0:0'"): never echo it */
		char *near = strstr(je.text, " near ");
		if (near)
			*near = 0;
		if (je.line < 0)
			return vt_errf(err, -VT_EFORMAT, "%s: not JSON: %s", file, je.text);
		return vt_errf(err, -VT_EFORMAT, "%s:%d:%d: not JSON: %s", file, je.line,
			       je.column, je.text);
	}
	if (!json_is_object(*out)) {
		json_decref(*out);
		*out = NULL;
		return vt_errf(err, -VT_EFORMAT, "%s: the document must be a JSON object", file);
	}
	return 0;
}

int vtj_load(const char *file, json_t **out, struct vt_err *err)
{
	char *buf;
	size_t len;
	int rc;

	*out = NULL;
	if ((rc = vtj_read_file(file, VTJ_MAX_FILE_BYTES, &buf, &len, err)))
		return rc > -VT_EBASE ? -VT_EFORMAT : rc; /* as ever: an unreadable document */
	rc = vtj_load_bytes(file, buf, len, out, err);
	free(buf);
	return rc;
}

static const char *type_name(const json_t *v)
{
	switch (json_typeof(v)) {
	case JSON_OBJECT: return "an object";
	case JSON_ARRAY: return "an array";
	case JSON_STRING: return "a string";
	case JSON_INTEGER: return "an integer";
	case JSON_REAL: return "a number";
	case JSON_TRUE: case JSON_FALSE: return "a boolean";
	default: return "null";
	}
}

static int missing(const char *where, const char *key, const char *what, struct vt_err *err)
{
	return vt_errf(err, -VT_EMISSING, "%s.%s: missing (expected %s)", where, key, what);
}

static int check_num(const json_t *v, double lo, double hi, double *out, const char *where,
		     const char *key, struct vt_err *err)
{
	double d;

	if (!json_is_number(v))
		return vt_errf(err, -VT_ECONFIG, "%s.%s: expected a number, got %s", where, key,
			       type_name(v));
	d = json_number_value(v);
	if (!isfinite(d) || d < lo || d > hi)
		return vt_errf(err, -VT_ECONFIG, "%s.%s: %g is outside [%g, %g]", where, key, d,
			       lo, hi);
	*out = d;
	return 0;
}

int vtj_num(const json_t *obj, const char *key, double lo, double hi, double *out,
	    const char *where, struct vt_err *err)
{
	const json_t *v = json_object_get(obj, key);

	if (!v)
		return missing(where, key, "a number", err);
	return check_num(v, lo, hi, out, where, key, err);
}

int vtj_num_opt(const json_t *obj, const char *key, double lo, double hi, double dflt,
		double *out, const char *where, struct vt_err *err)
{
	const json_t *v = json_object_get(obj, key);

	if (!v) {
		*out = dflt;
		return 0;
	}
	return check_num(v, lo, hi, out, where, key, err);
}

static int check_int(const json_t *v, long lo, long hi, long *out, const char *where,
		     const char *key, struct vt_err *err)
{
	double d;

	if (json_is_integer(v)) {
		json_int_t i = json_integer_value(v);
		if (i < lo || i > hi)
			return vt_errf(err, -VT_ECONFIG, "%s.%s: %lld is outside [%ld, %ld]", where,
				       key, (long long)i, lo, hi);
		*out = (long)i;
		return 0;
	}
	if (json_is_real(v)) {
		d = json_real_value(v);
		if (d == floor(d) && d >= (double)lo && d <= (double)hi) {
			*out = (long)d;
			return 0;
		}
		return vt_errf(err, -VT_ECONFIG, "%s.%s: %g is not an integer in [%ld, %ld]",
			       where, key, d, lo, hi);
	}
	return vt_errf(err, -VT_ECONFIG, "%s.%s: expected an integer, got %s", where, key,
		       type_name(v));
}

int vtj_int(const json_t *obj, const char *key, long lo, long hi, long *out,
	    const char *where, struct vt_err *err)
{
	const json_t *v = json_object_get(obj, key);

	if (!v)
		return missing(where, key, "an integer", err);
	return check_int(v, lo, hi, out, where, key, err);
}

int vtj_int_opt(const json_t *obj, const char *key, long lo, long hi, long dflt, long *out,
		const char *where, struct vt_err *err)
{
	const json_t *v = json_object_get(obj, key);

	if (!v) {
		*out = dflt;
		return 0;
	}
	return check_int(v, lo, hi, out, where, key, err);
}

int vtj_bool_opt(const json_t *obj, const char *key, bool dflt, bool *out, const char *where,
		 struct vt_err *err)
{
	const json_t *v = json_object_get(obj, key);

	if (!v) {
		*out = dflt;
		return 0;
	}
	if (!json_is_boolean(v))
		return vt_errf(err, -VT_ECONFIG, "%s.%s: expected true or false, got %s", where,
			       key, type_name(v));
	*out = json_is_true(v);
	return 0;
}

int vtj_str(const json_t *obj, const char *key, const char **out, const char *where,
	    struct vt_err *err)
{
	const json_t *v = json_object_get(obj, key);

	if (!v)
		return missing(where, key, "a string", err);
	if (!json_is_string(v))
		return vt_errf(err, -VT_ECONFIG, "%s.%s: expected a string, got %s", where, key,
			       type_name(v));
	*out = json_string_value(v);
	return 0;
}

int vtj_str_opt(const json_t *obj, const char *key, const char *dflt, const char **out,
		const char *where, struct vt_err *err)
{
	if (!json_object_get(obj, key)) {
		*out = dflt;
		return 0;
	}
	return vtj_str(obj, key, out, where, err);
}

int vtj_vec(const json_t *obj, const char *key, size_t n, double lo, double hi, double *out,
	    const char *where, struct vt_err *err)
{
	const json_t *v = json_object_get(obj, key);
	char sub[64];

	if (!v)
		return missing(where, key, "an array of numbers", err);
	if (!json_is_array(v) || json_array_size(v) != n)
		return vt_errf(err, -VT_ECONFIG, "%s.%s: expected an array of %zu numbers", where,
			       key, n);
	for (size_t i = 0; i < n; i++) {
		snprintf(sub, sizeof(sub), "%s[%zu]", key, i);
		int rc = check_num(json_array_get(v, i), lo, hi, &out[i], where, sub, err);
		if (rc)
			return rc;
	}
	return 0;
}

int vtj_vec_opt(const json_t *obj, const char *key, size_t n, double lo, double hi,
		const double *dflt, double *out, const char *where, struct vt_err *err)
{
	if (!json_object_get(obj, key)) {
		memcpy(out, dflt, n * sizeof(double));
		return 0;
	}
	return vtj_vec(obj, key, n, lo, hi, out, where, err);
}

int vtj_obj(const json_t *obj, const char *key, json_t **out, const char *where,
	    struct vt_err *err)
{
	json_t *v = json_object_get(obj, key);

	if (!v)
		return missing(where, key, "an object", err);
	if (!json_is_object(v))
		return vt_errf(err, -VT_ECONFIG, "%s.%s: expected an object, got %s", where, key,
			       type_name(v));
	*out = v;
	return 0;
}

int vtj_arr(const json_t *obj, const char *key, json_t **out, const char *where,
	    struct vt_err *err)
{
	json_t *v = json_object_get(obj, key);

	if (!v)
		return missing(where, key, "an array", err);
	if (!json_is_array(v))
		return vt_errf(err, -VT_ECONFIG, "%s.%s: expected an array, got %s", where, key,
			       type_name(v));
	*out = v;
	return 0;
}

int vtj_known_keys(const json_t *obj, const char *const *allowed, const char *where,
		   struct vt_err *err)
{
	const char *key;
	json_t *v;

	json_object_foreach((json_t *)obj, key, v) {
		bool ok = false;
		for (const char *const *a = allowed; *a; a++)
			if (!strcmp(*a, key))
				ok = true;
		if (!ok)
			return vt_errf(err, -VT_ECONFIG, "%s.%s: unknown field", where, key);
	}
	return 0;
}

const char *vtj_where_index(char *buf, size_t size, const char *where, const char *key,
			    size_t i)
{
	snprintf(buf, size, "%s.%s[%zu]", where, key, i);
	return buf;
}

const char *vtj_where_key(char *buf, size_t size, const char *where, const char *key)
{
	snprintf(buf, size, "%s.%s", where, key);
	return buf;
}
