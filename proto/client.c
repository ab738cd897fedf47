#include "proto/client.h"

#include <errno.h>
#include <grp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include "proto/rpc.h"

#include "lib/monoclock.h"

#define MAX_QUEUED_EVENTS 4096

struct event {
	char *method;
	json_t *params;
};

struct client {
	int fd;
	char path[108];
	json_int_t next_id;
	struct rpc_linebuf in;
	struct event *ev;       /* ring of queued notifications */
	size_t ev_head, ev_count;
};

int client_connect(const char *path, struct client **out, struct vt_err *err)
{
	struct sockaddr_un sa;
	struct client *c;
	int fd, e;

	*out = NULL;
	if (strlen(path) >= sizeof(sa.sun_path))
		return vt_errf(err, -ENAMETOOLONG, "control socket %s: path too long", path);
	fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd < 0)
		return vt_errf(err, -errno, "socket: %s", strerror(errno));
	memset(&sa, 0, sizeof(sa));
	sa.sun_family = AF_UNIX;
	memcpy(sa.sun_path, path, strlen(path) + 1);
	while (connect(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0) {
		struct stat st;
		e = errno;
		if (e == EINTR)
			continue;
		close(fd);
		if (e == ENOENT)
			return vt_errf(err, -e, "scannerd is not running: no control socket at %s "
				       "(start it: systemctl start scannerd)", path);
		if (e == ECONNREFUSED)
			return vt_errf(err, -e, "scannerd is not running: %s is a stale socket",
				       path);
		if (e == EACCES || e == EPERM) {
			char buf[4096];
			struct group gr, *res = NULL;
			if (stat(path, &st) == 0 &&
			    getgrgid_r(st.st_gid, &gr, buf, sizeof(buf), &res) == 0 && res)
				return vt_errf(err, -e, "permission denied on %s: you must be in "
					       "group %s to talk to scannerd", path, res->gr_name);
			if (stat(path, &st) == 0)
				return vt_errf(err, -e, "permission denied on %s: you must be in "
					       "group %u to talk to scannerd", path, (unsigned)st.st_gid);
			return vt_errf(err, -e, "permission denied on %s", path);
		}
		return vt_errf(err, -e, "cannot connect to scannerd at %s: %s", path, strerror(e));
	}
	c = calloc(1, sizeof(*c));
	if (!c) {
		close(fd);
		return vt_errf(err, -ENOMEM, "out of memory");
	}
	c->ev = calloc(MAX_QUEUED_EVENTS, sizeof(*c->ev));
	if (!c->ev) {
		free(c);
		close(fd);
		return vt_errf(err, -ENOMEM, "out of memory");
	}
	c->fd = fd;
	c->next_id = 1;
	snprintf(c->path, sizeof(c->path), "%s", path);
	rpc_lb_init(&c->in, 64u << 20);
	*out = c;
	return 0;
}

void client_close(struct client *c)
{
	if (!c)
		return;
	close(c->fd);
	while (c->ev_count) {
		struct event *e = &c->ev[c->ev_head];
		free(e->method);
		json_decref(e->params);
		c->ev_head = (c->ev_head + 1) % MAX_QUEUED_EVENTS;
		c->ev_count--;
	}
	free(c->ev);
	rpc_lb_free(&c->in);
	free(c);
}

int client_fd(const struct client *c) { return c->fd; }

static int send_all(struct client *c, const char *buf, size_t n, struct vt_err *err)
{
	while (n) {
		ssize_t w = send(c->fd, buf, n, MSG_NOSIGNAL);
		if (w < 0 && errno == EINTR)
			continue;
		if (w < 0)
			return vt_errf(err, -EPIPE, "scannerd closed the connection (%s)",
				       strerror(errno));
		buf += w;
		n -= (size_t)w;
	}
	return 0;
}

static void queue_event(struct client *c, const struct rpc_response *r)
{
	struct event *e;

	if (c->ev_count == MAX_QUEUED_EVENTS) { /* drop the oldest */
		e = &c->ev[c->ev_head];
		free(e->method);
		json_decref(e->params);
		c->ev_head = (c->ev_head + 1) % MAX_QUEUED_EVENTS;
		c->ev_count--;
	}
	e = &c->ev[(c->ev_head + c->ev_count) % MAX_QUEUED_EVENTS];
	e->method = strdup(r->method);
	e->params = r->params ? json_incref(r->params) : json_object();
	c->ev_count++;
}

/*
 * Read until a response with id `want` (or, want < 0, until any event is
 * queued) or the deadline. Returns 1 with *resp filled, 0 on timeout, <0.
 */
static int pump(struct client *c, json_int_t want, long long deadline, struct rpc_response *resp,
		struct vt_err *err)
{
	for (;;) {
		char *line;
		size_t len;
		int got;
		while ((got = rpc_lb_next(&c->in, &line, &len)) != 0) {
			struct rpc_response r;
			int rc;
			if (got < 0)
				return vt_errf(err, -EPROTO,
					       "scannerd sent a line longer than %zu bytes",
					       c->in.max);
			if (!len)
				continue;
			rc = rpc_parse_response(line, len, &r, err);
			if (rc) {
				rpc_response_free(&r);
				return rc;
			}
			if (r.notification) {
				queue_event(c, &r);
				rpc_response_free(&r);
				if (want < 0)
					return 1;
				continue;
			}
			if (r.code == -32003 || (r.id == -1 && r.code)) {
				/* connection-level error (too many clients, oversized line) */
				rc = vt_errf(err, -EPIPE, "scannerd refused the connection: %s",
					     r.message ? r.message : "");
				rpc_response_free(&r);
				return rc;
			}
			if (want >= 0 && r.id == want) {
				*resp = r;
				return 1;
			}
			rpc_response_free(&r);
		}
		long long left = deadline - mono_ms();
		if (left <= 0)
			return 0;
		struct pollfd p = {c->fd, POLLIN, 0};
		int pr = poll(&p, 1, left > 1000000 ? 1000000 : (int)left);
		if (pr < 0 && errno == EINTR)
			continue;
		if (pr < 0)
			return vt_errf(err, -errno, "poll: %s", strerror(errno));
		if (pr == 0)
			continue;
		long n = rpc_lb_read(&c->in, c->fd);
		if (n == 0)
			return vt_errf(err, -EPIPE, "scannerd closed the connection");
		if (n == -EAGAIN || n == -EINTR)
			continue;
		if (n < 0)
			return vt_errf(err, (int)n, "reading from scannerd: %s", vt_strerror((int)n));
	}
}

int client_call(struct client *c, const char *method, json_t *params, int timeout_ms,
		json_t **result, int *rpc_code, struct vt_err *err)
{
	struct rpc_response r;
	json_int_t id = c->next_id++;
	size_t n;
	char *line = rpc_request_line(id, method, params, &n);
	int rc;

	*result = NULL;
	if (rpc_code)
		*rpc_code = 0;
	if (!line)
		return vt_errf(err, -ENOMEM, "out of memory");
	rc = send_all(c, line, n, err);
	free(line);
	if (rc) {
		/* a refusal (-32003) may have closed the socket first: report its reason */
		int why = pump(c, id, mono_ms() + 1000, &r, err);
		if (why == 1)
			rpc_response_free(&r);
		return why < 0 ? why : rc;
	}
	rc = pump(c, id, mono_ms() + timeout_ms, &r, err);
	if (rc == 0)
		return vt_errf(err, -VT_ETIMEOUT, "scannerd did not answer %s within %d ms",
			       method, timeout_ms);
	if (rc < 0)
		return rc;
	if (r.code) {
		if (rpc_code)
			*rpc_code = r.code;
		rc = vt_errf(err, -VT_EDEVICE, "%s", r.message ? r.message : "error");
		rpc_response_free(&r);
		return rc;
	}
	*result = json_incref(r.result);
	rpc_response_free(&r);
	return 0;
}

int client_next_event(struct client *c, int timeout_ms, char **method, json_t **params,
		      struct vt_err *err)
{
	if (!c->ev_count) {
		struct rpc_response dummy;
		int rc = pump(c, -1, mono_ms() + timeout_ms, &dummy, err);
		if (rc <= 0)
			return rc;
	}
	if (!c->ev_count)
		return 0;
	*method = c->ev[c->ev_head].method;
	*params = c->ev[c->ev_head].params;
	c->ev_head = (c->ev_head + 1) % MAX_QUEUED_EVENTS;
	c->ev_count--;
	return 1;
}
