/*
 * rpc — the JSON-RPC 2.0 codec of scannerd's control socket (proto/schema.md).
 *
 * One JSON object per line ('\n' terminated, UTF-8, no embedded newlines: the
 * encoder emits compact JSON). Requests carry "jsonrpc": "2.0", "method",
 * optional "params" (object) and "id" (integer or string; absent = a
 * notification that gets no answer). Responses carry "result" or "error"
 * {code, message, data?}; server notifications (events) carry "method" and
 * "params" and no id. Batches are not supported (answered -32600).
 *
 * Also the bounded, non-blocking line input and output buffers both ends use:
 * a line longer than the limit is an error (never an unbounded allocation),
 * and output that piles up beyond its limit is refused so that the server
 * can drop a client that never reads instead of waiting for it.
 *
 * Workload: a handful of requests per second per client; status replies of a
 * few kB; event streams of tens of lines per second. Not thread-safe per
 * object; independent objects may be used from different threads.
 */
#ifndef VT_RPC_H
#define VT_RPC_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <jansson.h>

#include "lib/error.h"

#define RPC_MAX_LINE_DEFAULT ((size_t)1 << 20)

/* JSON-RPC 2.0 error codes, plus ours in the server range -32000..-32099. */
enum rpc_code {
	RPC_PARSE_ERROR = -32700,
	RPC_INVALID_REQUEST = -32600,
	RPC_METHOD_NOT_FOUND = -32601,
	RPC_INVALID_PARAMS = -32602,
	RPC_INTERNAL_ERROR = -32603,
	RPC_PERMISSION_DENIED = -32001, /* an observer asked for an operator's call */
	RPC_WRONG_STATE = -32002,       /* e.g. scan.pause with no scan running */
	RPC_TOO_MANY_CLIENTS = -32003,  /* sent once, then the connection is closed */
	RPC_FAILED = -32004,            /* the action was tried and failed (data says why) */
};

/* A parsed request. All pointers borrow from doc; free with rpc_request_free. */
struct rpc_request {
	json_t *doc;
	json_t *id;             /* NULL for a notification; json null when unknown */
	const char *method;
	json_t *params;         /* an object (empty if absent) */
};

/*
 * Parse one request line (without its '\n'). Returns 0, or an rpc_code with
 * msg filled; req->id is then the request's id if it could be read (so the
 * error can be answered), else json null. req is always safe to free.
 */
int rpc_parse_request(const char *line, size_t len, struct rpc_request *req, char *msg,
		      size_t msg_size);
void rpc_request_free(struct rpc_request *req);

/* A parsed response or notification (client side). Borrowed from doc. */
struct rpc_response {
	json_t *doc;
	bool notification;      /* "method" + "params", no id */
	const char *method;
	json_t *params;
	json_int_t id;          /* -1 if absent or not an integer */
	json_t *result;         /* NULL on error */
	int code;               /* 0, or the error code */
	const char *message;    /* error message */
	json_t *data;           /* error data or NULL */
};
int rpc_parse_response(const char *line, size_t len, struct rpc_response *resp,
		       struct vt_err *err);
void rpc_response_free(struct rpc_response *resp);

/*
 * Encoders: one line each, '\n' included, caller frees (free()). The json_t
 * arguments are stolen (NULL allowed for params/data); id is borrowed.
 * They return NULL only if memory runs out.
 */
char *rpc_result_line(const json_t *id, json_t *result, size_t *len);
char *rpc_error_line(const json_t *id, int code, const char *message, json_t *data,
		     size_t *len);
char *rpc_notify_line(const char *method, json_t *params, size_t *len);
char *rpc_request_line(json_int_t id, const char *method, json_t *params, size_t *len);

/*
 * Bounded input: lines from a non-blocking fd, with a budget. rpc_lb_read()
 * reads only when no complete line is waiting, and at most RPC_LB_READ_BYTES
 * at a time, so a buffer never holds more than one unfinished line of up to
 * max bytes plus one read: a peer that sends faster than its lines are taken
 * waits in its socket, not in our memory. Every byte is examined for '\n'
 * once (the scan resumes where it stopped), and bytes are moved to the front
 * only when the room behind them runs out.
 */
#define RPC_LB_READ_BYTES ((size_t)65536)
struct rpc_linebuf {
	char *buf;              /* owned */
	size_t len, cap;        /* bytes held, allocated */
	size_t max;             /* longest line accepted, bytes (without '\n') */
	size_t start;           /* first byte not yet returned as a line */
	size_t scan;            /* first byte not yet examined for '\n' (>= start) */
	size_t eol;             /* the '\n' ending the line at start, when have_line */
	bool have_line;         /* a complete line starts at start */
	int err;                /* -E2BIG once a line passed max (sticky), else 0 */
};
void rpc_lb_init(struct rpc_linebuf *lb, size_t max_line);
void rpc_lb_free(struct rpc_linebuf *lb);
/*
 * Read what the fd has (one read of at most RPC_LB_READ_BYTES): > 0 bytes
 * read, 0 at end of file, -EAGAIN when nothing is there, -E2BIG if a line
 * grew past the limit, -EBUSY (nothing read) while a complete line is still
 * waiting for rpc_lb_next(), else -errno.
 */
long rpc_lb_read(struct rpc_linebuf *lb, int fd);
/*
 * Next complete line (NUL-terminated, '\n' and a trailing '\r' stripped,
 * borrowed until the next call on lb): 1, 0 if no complete line is held, or
 * -E2BIG if the next line is longer than max (the stream cannot go on).
 */
int rpc_lb_next(struct rpc_linebuf *lb, char **line, size_t *len);
/* True when rpc_lb_next() would return a line or an error without more input. */
bool rpc_lb_ready(struct rpc_linebuf *lb);
/* Feed bytes directly (for tests and in-memory use; no budget); -E2BIG as rpc_lb_read. */
int rpc_lb_feed(struct rpc_linebuf *lb, const void *data, size_t len);

/* Bounded output. */
struct rpc_outbuf {
	char *buf;              /* owned */
	size_t off, len, cap;   /* unsent bytes are buf[off, len) */
	size_t max;             /* most unsent bytes held */
};
void rpc_ob_init(struct rpc_outbuf *ob, size_t max_bytes);
void rpc_ob_free(struct rpc_outbuf *ob);
/* Queue bytes; -ENOBUFS if the unsent total would pass max (nothing queued). */
int rpc_ob_append(struct rpc_outbuf *ob, const void *data, size_t len);
/* Write what the fd takes now (never blocks on a non-blocking fd): 0, or -errno (EPIPE...). */
int rpc_ob_flush(struct rpc_outbuf *ob, int fd);
static inline size_t rpc_ob_pending(const struct rpc_outbuf *ob) { return ob->len - ob->off; }

#endif
