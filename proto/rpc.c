#include "proto/rpc.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

static void set_msg(char *msg, size_t size, const char *text)
{
	if (msg && size)
		snprintf(msg, size, "%s", text);
}

int rpc_parse_request(const char *line, size_t len, struct rpc_request *req, char *msg,
		      size_t msg_size)
{
	json_error_t je;
	json_t *v;

	memset(req, 0, sizeof(*req));
	req->id = json_null();
	if (memchr(line, 0, len)) {
		set_msg(msg, msg_size, "NUL byte in request");
		return RPC_PARSE_ERROR;
	}
	req->doc = json_loadb(line, len, JSON_REJECT_DUPLICATES | JSON_DECODE_ANY, &je);
	if (!req->doc) {
		if (msg) {
			/* jansson quotes the offending bytes ("near '...'"): they may not be
			 * UTF-8, and the answer must be (fuzz_rpc) */
			char *near = strstr(je.text, " near ");
			if (near)
				*near = 0;
			snprintf(msg, msg_size, "parse error at column %d: %s", je.column, je.text);
		}
		return RPC_PARSE_ERROR;
	}
	if (json_is_array(req->doc)) {
		set_msg(msg, msg_size, "batch requests are not supported");
		return RPC_INVALID_REQUEST;
	}
	if (!json_is_object(req->doc)) {
		set_msg(msg, msg_size, "a request must be a JSON object");
		return RPC_INVALID_REQUEST;
	}
	v = json_object_get(req->doc, "id");
	if (v) {
		if (!json_is_integer(v) && !json_is_string(v) && !json_is_null(v)) {
			set_msg(msg, msg_size, "id must be an integer, a string or null");
			return RPC_INVALID_REQUEST;
		}
		json_decref(req->id);
		req->id = json_incref(v);
	}
	v = json_object_get(req->doc, "jsonrpc");
	if (!json_is_string(v) || strcmp(json_string_value(v), "2.0")) {
		set_msg(msg, msg_size, "\"jsonrpc\" must be \"2.0\"");
		return RPC_INVALID_REQUEST;
	}
	v = json_object_get(req->doc, "method");
	if (!json_is_string(v) || !json_string_length(v)) {
		set_msg(msg, msg_size, "\"method\" must be a non-empty string");
		return RPC_INVALID_REQUEST;
	}
	req->method = json_string_value(v);
	v = json_object_get(req->doc, "params");
	if (v && json_is_array(v) && json_array_size(v) == 0) {
		req->params = json_object();
	} else if (v && !json_is_object(v)) {
		set_msg(msg, msg_size, "\"params\" must be an object");
		return RPC_INVALID_PARAMS;
	} else {
		req->params = v ? json_incref(v) : json_object();
	}
	{
		const char *key;
		json_t *val;
		json_object_foreach(req->doc, key, val)
		{
			if (strcmp(key, "jsonrpc") && strcmp(key, "method") &&
			    strcmp(key, "params") && strcmp(key, "id")) {
				/* cut at 64 bytes, never inside a UTF-8 sequence: the
				 * error line must stay valid JSON */
				int n = (int)strnlen(key, 64);
				while (n > 0 && key[n] && ((unsigned char)key[n] & 0xc0) == 0x80)
					n--;
				if (msg)
					snprintf(msg, msg_size, "unknown member \"%.*s\"", n, key);
				return RPC_INVALID_REQUEST;
			}
		}
	}
	if (!json_object_get(req->doc, "id")) {
		json_decref(req->id);
		req->id = NULL;
	}
	return 0;
}

void rpc_request_free(struct rpc_request *req)
{
	json_decref(req->params);
	json_decref(req->id);
	json_decref(req->doc);
	memset(req, 0, sizeof(*req));
}

int rpc_parse_response(const char *line, size_t len, struct rpc_response *r,
		       struct vt_err *err)
{
	json_error_t je;
	json_t *v, *e;

	memset(r, 0, sizeof(*r));
	r->id = -1;
	r->doc = json_loadb(line, len, 0, &je);
	if (!r->doc || !json_is_object(r->doc))
		return vt_errf(err, -VT_EFORMAT, "scannerd sent a line that is not a JSON object: %s",
			       r->doc ? "not an object" : je.text);
	v = json_object_get(r->doc, "jsonrpc");
	if (!json_is_string(v) || strcmp(json_string_value(v), "2.0"))
		return vt_errf(err, -VT_EFORMAT, "scannerd reply lacks \"jsonrpc\": \"2.0\"");
	v = json_object_get(r->doc, "method");
	if (v) {
		if (!json_is_string(v))
			return vt_errf(err, -VT_EFORMAT, "notification method is not a string");
		r->notification = true;
		r->method = json_string_value(v);
		r->params = json_object_get(r->doc, "params");
		return 0;
	}
	v = json_object_get(r->doc, "id");
	if (json_is_integer(v))
		r->id = json_integer_value(v);
	e = json_object_get(r->doc, "error");
	if (e) {
		json_t *c = json_object_get(e, "code"), *m = json_object_get(e, "message");
		if (!json_is_integer(c) || !json_is_string(m))
			return vt_errf(err, -VT_EFORMAT, "error object lacks code or message");
		r->code = (int)json_integer_value(c);
		if (r->code == 0)
			r->code = RPC_INTERNAL_ERROR;
		r->message = json_string_value(m);
		r->data = json_object_get(e, "data");
		return 0;
	}
	r->result = json_object_get(r->doc, "result");
	if (!r->result)
		return vt_errf(err, -VT_EFORMAT, "reply has neither result nor error");
	return 0;
}

void rpc_response_free(struct rpc_response *r)
{
	json_decref(r->doc);
	memset(r, 0, sizeof(*r));
}

static char *dump_line(json_t *doc, size_t *len)
{
	size_t n;
	char *s;

	if (!doc)
		return NULL;
	n = json_dumpb(doc, NULL, 0, JSON_COMPACT);
	s = n ? malloc(n + 1) : NULL;
	if (s && json_dumpb(doc, s, n, JSON_COMPACT) == n) {
		s[n] = '\n';
		if (len)
			*len = n + 1;
	} else {
		free(s);
		s = NULL;
	}
	json_decref(doc);
	return s;
}

char *rpc_result_line(const json_t *id, json_t *result, size_t *len)
{
	return dump_line(json_pack("{s:s, s:o, s:O}", "jsonrpc", "2.0", "result",
				   result ? result : json_null(), "id", id ? id : json_null()),
			 len);
}

char *rpc_error_line(const json_t *id, int code, const char *message, json_t *data,
		     size_t *len)
{
	json_t *e = json_pack("{s:i, s:s}", "code", code, "message", message ? message : "");

	if (e && data)
		json_object_set_new(e, "data", data);
	else
		json_decref(data);
	if (!e)
		return NULL;
	return dump_line(json_pack("{s:s, s:o, s:O}", "jsonrpc", "2.0", "error", e, "id",
				   id ? id : json_null()),
			 len);
}

char *rpc_notify_line(const char *method, json_t *params, size_t *len)
{
	return dump_line(json_pack("{s:s, s:s, s:o}", "jsonrpc", "2.0", "method", method,
				   "params", params ? params : json_object()),
			 len);
}

char *rpc_request_line(json_int_t id, const char *method, json_t *params, size_t *len)
{
	return dump_line(json_pack("{s:s, s:s, s:o, s:I}", "jsonrpc", "2.0", "method", method,
				   "params", params ? params : json_object(), "id", id),
			 len);
}

/* First allocation; a buffer that empties past LB_KEEP_BYTES is given back. */
#define LB_INITIAL_BYTES ((size_t)16384)
#define LB_KEEP_BYTES ((size_t)65536)
/* Least room behind the held bytes for a read (fewer: move them, then grow). */
#define LB_MIN_ROOM ((size_t)4096)

void rpc_lb_init(struct rpc_linebuf *lb, size_t max_line)
{
	memset(lb, 0, sizeof(*lb));
	lb->max = max_line ? max_line : RPC_MAX_LINE_DEFAULT;
}

void rpc_lb_free(struct rpc_linebuf *lb)
{
	free(lb->buf);
	memset(lb, 0, sizeof(*lb));
}

/*
 * Look for the '\n' ending the line at start, from the first byte not yet
 * examined (so no byte is examined twice), and check the line against max.
 */
static void lb_scan(struct rpc_linebuf *lb)
{
	const char *nl = NULL;

	if (lb->have_line || lb->err)
		return;
	if (lb->scan < lb->len)
		nl = memchr(lb->buf + lb->scan, '\n', lb->len - lb->scan);
	if (!nl) {
		lb->scan = lb->len;
		if (lb->len - lb->start > lb->max)
			lb->err = -E2BIG;
		return;
	}
	lb->eol = (size_t)(nl - lb->buf);
	lb->scan = lb->eol + 1;
	if (lb->eol - lb->start > lb->max)
		lb->err = -E2BIG;
	else
		lb->have_line = true;
}

/*
 * Room for want more bytes behind the held ones: returned lines are dropped
 * first (moving the rest to the front only when the room behind is short),
 * then the buffer grows. Growth for reads stops at max + RPC_LB_READ_BYTES.
 */
static int lb_reserve(struct rpc_linebuf *lb, size_t want)
{
	size_t need, cap, limit;
	char *nb;

	if (lb->start == lb->len) {
		lb->start = lb->len = lb->scan = 0;
		if (lb->cap > LB_KEEP_BYTES && want <= LB_INITIAL_BYTES) {
			free(lb->buf);
			lb->buf = NULL;
			lb->cap = 0;
		}
	}
	if (lb->cap - lb->len >= want)
		return 0;
	if (lb->start) {
		memmove(lb->buf, lb->buf + lb->start, lb->len - lb->start);
		lb->len -= lb->start;
		lb->scan -= lb->start;
		lb->eol -= lb->have_line ? lb->start : 0;
		lb->start = 0;
		if (lb->cap - lb->len >= want)
			return 0;
	}
	if (want > SIZE_MAX / 4 - lb->len)
		return -ENOMEM;
	need = lb->len + want;
	limit = lb->max + RPC_LB_READ_BYTES;
	cap = lb->cap ? lb->cap : LB_INITIAL_BYTES;
	while (cap < need)
		cap *= 2;
	if (cap > limit && need <= limit)
		cap = limit;
	nb = realloc(lb->buf, cap);
	if (!nb)
		return -ENOMEM;
	lb->buf = nb;
	lb->cap = cap;
	return 0;
}

int rpc_lb_feed(struct rpc_linebuf *lb, const void *data, size_t len)
{
	int rc = lb_reserve(lb, len);

	if (rc)
		return rc;
	if (len)
		memcpy(lb->buf + lb->len, data, len);
	lb->len += len;
	lb_scan(lb);
	return lb->err;
}

long rpc_lb_read(struct rpc_linebuf *lb, int fd)
{
	size_t room;
	ssize_t n;
	int rc;

	lb_scan(lb);
	if (lb->err)
		return lb->err;
	if (lb->have_line)
		return -EBUSY; /* the budget: lines waiting are taken before more is read */
	rc = lb_reserve(lb, LB_MIN_ROOM);
	if (rc)
		return rc;
	room = lb->cap - lb->len;
	if (room > RPC_LB_READ_BYTES)
		room = RPC_LB_READ_BYTES;
	do
		n = read(fd, lb->buf + lb->len, room);
	while (n < 0 && errno == EINTR);
	if (n < 0)
		return errno == EWOULDBLOCK ? -EAGAIN : -errno;
	if (n == 0)
		return 0;
	lb->len += (size_t)n;
	lb_scan(lb);
	return lb->err ? lb->err : (long)n;
}

bool rpc_lb_ready(struct rpc_linebuf *lb)
{
	lb_scan(lb);
	return lb->have_line || lb->err;
}

int rpc_lb_next(struct rpc_linebuf *lb, char **line, size_t *len)
{
	char *s;

	lb_scan(lb);
	if (lb->err)
		return lb->err;
	if (!lb->have_line)
		return 0;
	s = lb->buf + lb->start;
	lb->buf[lb->eol] = 0;
	*line = s;
	*len = lb->eol - lb->start;
	if (*len && s[*len - 1] == '\r')
		s[--*len] = 0;
	lb->start = lb->eol + 1;
	lb->have_line = false;
	return 1;
}

void rpc_ob_init(struct rpc_outbuf *ob, size_t max_bytes)
{
	memset(ob, 0, sizeof(*ob));
	ob->max = max_bytes;
}

void rpc_ob_free(struct rpc_outbuf *ob)
{
	free(ob->buf);
	memset(ob, 0, sizeof(*ob));
}

int rpc_ob_append(struct rpc_outbuf *ob, const void *data, size_t len)
{
	size_t pending = ob->len - ob->off;

	if (len > ob->max || pending > ob->max - len)
		return -ENOBUFS;
	if (ob->off) {
		memmove(ob->buf, ob->buf + ob->off, pending);
		ob->len = pending;
		ob->off = 0;
	}
	if (ob->len + len > ob->cap) {
		size_t cap = ob->cap ? ob->cap : 4096;
		char *nb;
		while (cap < ob->len + len)
			cap *= 2;
		nb = realloc(ob->buf, cap);
		if (!nb)
			return -ENOMEM;
		ob->buf = nb;
		ob->cap = cap;
	}
	memcpy(ob->buf + ob->len, data, len);
	ob->len += len;
	return 0;
}

int rpc_ob_flush(struct rpc_outbuf *ob, int fd)
{
	while (ob->off < ob->len) {
		ssize_t n = send(fd, ob->buf + ob->off, ob->len - ob->off,
				 MSG_NOSIGNAL | MSG_DONTWAIT);
		if (n < 0 && errno == ENOTSOCK)
			n = write(fd, ob->buf + ob->off, ob->len - ob->off);
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
			return 0;
		if (n < 0)
			return -errno;
		ob->off += (size_t)n;
	}
	ob->off = ob->len = 0;
	return 0;
}
