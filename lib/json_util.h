/*
 * json_util — reading JSON documents (rig, scenes, plans, capture sets) with
 * errors that name the file, the field and why.
 *
 * Every getter takes `where`, the path of the enclosing object as the user
 * would write it ("etc/rig-sim.json: cameras[2]"), and on failure fills err
 * with "<where>.<key>: <why>" and returns -VT_ECONFIG (or -VT_EMISSING for an
 * absent required field). Values are range-checked; NaN and Inf are refused.
 * Borrowed pointers (strings, sub-objects) live as long as the document.
 */
#ifndef VT_JSON_UTIL_H
#define VT_JSON_UTIL_H

#include <stdbool.h>
#include <stddef.h>

#include <jansson.h>

#include "lib/error.h"

/* Largest JSON document vtj_load reads (plans, rigs, capture sets are a few kB to MB). */
#define VTJ_MAX_FILE_BYTES ((size_t)64 << 20)

/*
 * Read a whole file that a user or a client named, without ever blocking:
 * opened non-blocking, and only a regular file (a FIFO, a device or a
 * folder is refused at once, naming the path), at most max bytes. Caller
 * owns *buf (free(); NUL-terminated, *len without the NUL).
 */
int vtj_read_file(const char *file, size_t max, char **buf, size_t *len, struct vt_err *err);

/*
 * Parse a file (read as vtj_read_file, VTJ_MAX_FILE_BYTES); syntax errors
 * name file, line and column and never quote the file's content (it may be
 * anything a client named, /etc/shadow included). Caller owns *out
 * (json_decref).
 */
int vtj_load(const char *file, json_t **out, struct vt_err *err);
/* The same for bytes already read; file only names them in errors. */
int vtj_load_bytes(const char *file, const char *buf, size_t len, json_t **out,
		   struct vt_err *err);

/* Required / optional numbers in [lo, hi]. */
int vtj_num(const json_t *obj, const char *key, double lo, double hi, double *out,
	    const char *where, struct vt_err *err);
int vtj_num_opt(const json_t *obj, const char *key, double lo, double hi, double dflt,
		double *out, const char *where, struct vt_err *err);
/* Integers in [lo, hi] (a JSON real with an integral value is accepted). */
int vtj_int(const json_t *obj, const char *key, long lo, long hi, long *out,
	    const char *where, struct vt_err *err);
int vtj_int_opt(const json_t *obj, const char *key, long lo, long hi, long dflt,
		long *out, const char *where, struct vt_err *err);
int vtj_bool_opt(const json_t *obj, const char *key, bool dflt, bool *out,
		 const char *where, struct vt_err *err);
/* Strings (borrowed). */
int vtj_str(const json_t *obj, const char *key, const char **out, const char *where,
	    struct vt_err *err);
int vtj_str_opt(const json_t *obj, const char *key, const char *dflt, const char **out,
		const char *where, struct vt_err *err);
/* An array of exactly n numbers, each in [lo, hi]. */
int vtj_vec(const json_t *obj, const char *key, size_t n, double lo, double hi,
	    double *out, const char *where, struct vt_err *err);
int vtj_vec_opt(const json_t *obj, const char *key, size_t n, double lo, double hi,
		const double *dflt, double *out, const char *where, struct vt_err *err);
/* A required object or array member (borrowed). */
int vtj_obj(const json_t *obj, const char *key, json_t **out, const char *where,
	    struct vt_err *err);
int vtj_arr(const json_t *obj, const char *key, json_t **out, const char *where,
	    struct vt_err *err);
/* Refuse members not in the NULL-terminated list `allowed` (typos in configs). */
int vtj_known_keys(const json_t *obj, const char *const *allowed, const char *where,
		   struct vt_err *err);
/* "<where>[i]" / "<where>.<key>" into buf, for descending into sub-objects. */
const char *vtj_where_index(char *buf, size_t size, const char *where, const char *key,
			    size_t i);
const char *vtj_where_key(char *buf, size_t size, const char *where, const char *key);

#endif
