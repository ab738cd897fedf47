/*
 * daemon/control driven in this thread as scannerd's main loop drives it
 * (ctrl_fill, poll with timeout 0 while ctrl_has_work, ctrl_handle), over a
 * Unix socket in a scratch folder, every loop bounded by a deadline:
 * pipelined requests are all answered without another write (issue 17 A)
 * and a flood of them does not starve another client.
 */
#include <errno.h>
#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "daemon/control.h"
#include "proto/rpc.h"
#include "tests/unit/check.h"

#define SOCK_GID 64331

static long long now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (long long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

static int m_echo(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		  struct ctrl_error *e)
{
	(void)user;
	(void)peer;
	(void)e;
	*result = json_incref(params);
	return 0;
}

static const struct ctrl_method methods[] = {{"t.echo", false, m_echo}};

struct srv {
	struct ctrl_server *ctrl;
	char path[256];
	struct pollfd fds[64];
};

static int srv_open(struct srv *s, size_t max_clients, size_t operator_slots, size_t per_uid)
{
	struct ctrl_config cc;
	struct vt_err err;
	const char *dir = check_tmpdir();

	memset(s, 0, sizeof(*s));
	chmod(dir, 0755); /* the observers' children must reach the socket */
	snprintf(s->path, sizeof(s->path), "%s/ctl.sock", dir);
	memset(&cc, 0, sizeof(cc));
	cc.path = s->path;
	cc.group = "64331";
	cc.max_clients = max_clients;
	(void)operator_slots;
	(void)per_uid;
	if (ctrl_open(&cc, methods, 1, NULL, &s->ctrl, &err)) {
		printf("  ctrl_open: %s\n", err.msg);
		return -1;
	}
	return 0;
}

/*
 * One turn of the main loop: fill, poll (0 ms while buffered requests wait,
 * else up to 20 ms, also waking for extra), handle. Returns extra's revents.
 */
static short srv_step(struct srv *s, int extra)
{
	size_t n = ctrl_fill(s->ctrl, s->fds, ctrl_max_fds(s->ctrl));

	s->fds[n].fd = extra;
	s->fds[n].events = POLLIN;
	s->fds[n].revents = 0;
	if (poll(s->fds, n + 1, ctrl_has_work(s->ctrl) ? 0 : 20) < 0 && errno != EINTR)
		return POLLERR;
	ctrl_handle(s->ctrl, s->fds, n);
	return s->fds[n].revents;
}

static int raw_connect(const char *path)
{
	struct sockaddr_un sa;
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);

	memset(&sa, 0, sizeof(sa));
	sa.sun_family = AF_UNIX;
	snprintf(sa.sun_path, sizeof(sa.sun_path), "%s", path);
	if (fd >= 0 && connect(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0) {
		close(fd);
		return -1;
	}
	return fd;
}

static bool send_all(int fd, const char *buf, size_t n)
{
	while (n) {
		ssize_t w = send(fd, buf, n, MSG_NOSIGNAL);
		if (w <= 0)
			return false;
		buf += w;
		n -= (size_t)w;
	}
	return true;
}

/* Reply lines read from a client fd without blocking. */
struct replies {
	struct rpc_linebuf lb;
	int fd;
	long count;             /* complete lines taken */
	long last_id;           /* id of the last one, -1 if none */
	bool in_order;          /* every id was the one after the last */
	bool eof;
};

static void replies_init(struct replies *r, int fd)
{
	memset(r, 0, sizeof(*r));
	rpc_lb_init(&r->lb, 1u << 20);
	r->fd = fd;
	r->last_id = -1;
	r->in_order = true;
	fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
}

static void replies_take(struct replies *r)
{
	char *line;
	size_t len;

	for (int k = 0; k < 1000; k++) {
		while (rpc_lb_next(&r->lb, &line, &len) == 1) {
			json_t *doc = json_loadb(line, len, 0, NULL);
			long id = doc ? (long)json_integer_value(json_object_get(doc, "id")) : -2;
			if (id != r->last_id + 1)
				r->in_order = false;
			r->last_id = id;
			r->count++;
			json_decref(doc);
		}
		long n = rpc_lb_read(&r->lb, r->fd);
		if (n == 0)
			r->eof = true;
		if (n <= 0)
			return;
	}
}

/* Requests t.echo with ids first..first+n-1, one line each, in one buffer. */
static char *requests(long first, long n, size_t *len)
{
	size_t cap = (size_t)n * 80 + 1, off = 0;
	char *buf = malloc(cap);

	for (long i = first; buf && i < first + n; i++)
		off += (size_t)snprintf(buf + off, cap - off,
					"{\"jsonrpc\":\"2.0\",\"method\":\"t.echo\",\"id\":%ld}\n", i);
	*len = off;
	return buf;
}

/* Issue 17 A: 100 requests in one write get 100 replies, the client writing nothing more. */
static void test_pipelined(void)
{
	struct srv s;
	struct replies r;
	size_t len;
	char *req;
	int fd;

	if (srv_open(&s, 8, 2, 4)) {
		CHECK(0);
		return;
	}
	fd = raw_connect(s.path);
	CHECK(fd >= 0);
	req = requests(0, 100, &len);
	CHECK(req && send_all(fd, req, len));
	free(req);
	replies_init(&r, fd);
	for (long long end = now_ms() + 5000; r.count < 100 && now_ms() < end;) {
		srv_step(&s, fd);
		replies_take(&r);
	}
	CHECK(r.count == 100 && r.in_order);
	if (r.count != 100)
		printf("  %ld of 100 pipelined requests answered\n", r.count);
	/* nothing left over, so the loop may sleep again */
	CHECK(!ctrl_has_work(s.ctrl));
	rpc_lb_free(&r.lb);
	close(fd);
	ctrl_close(s.ctrl);
}

/*
 * A client with 2000 requests pipelined gets its turn like the others: a
 * second client's one request is answered while most of the first's wait.
 */
static void test_pipelined_fair(void)
{
	struct srv s;
	struct replies a, b;
	size_t len, sent = 0;
	char *req, one[128];
	long a_before_b = -1;
	int fa, fb;

	if (srv_open(&s, 8, 2, 4)) {
		CHECK(0);
		return;
	}
	fa = raw_connect(s.path);
	fb = raw_connect(s.path);
	CHECK(fa >= 0 && fb >= 0);
	replies_init(&a, fa);
	replies_init(&b, fb);
	req = requests(0, 2000, &len);
	/* as much as the socket takes now; the rest is fed in the loop below */
	while (sent < len) {
		ssize_t w = send(fa, req + sent, len - sent, MSG_NOSIGNAL | MSG_DONTWAIT);
		if (w <= 0)
			break;
		sent += (size_t)w;
	}
	snprintf(one, sizeof(one), "{\"jsonrpc\":\"2.0\",\"method\":\"t.echo\",\"id\":0}\n");
	CHECK(send_all(fb, one, strlen(one)));
	for (long long end = now_ms() + 10000; (a.count < 2000 || b.count < 1) && now_ms() < end;) {
		ssize_t w = sent < len ? send(fa, req + sent, len - sent, MSG_NOSIGNAL | MSG_DONTWAIT) : 0;
		if (w > 0)
			sent += (size_t)w;
		srv_step(&s, -1);
		replies_take(&a);
		replies_take(&b);
		if (b.count && a_before_b < 0)
			a_before_b = a.count;
	}
	free(req);
	CHECK(a.count == 2000 && a.in_order && b.count == 1);
	CHECK(a_before_b >= 0 && a_before_b < 500);
	if (a_before_b < 0 || a_before_b >= 500)
		printf("  %ld of the first client's replies came before the second's one\n",
		       a_before_b);
	rpc_lb_free(&a.lb);
	rpc_lb_free(&b.lb);
	close(fa);
	close(fb);
	ctrl_close(s.ctrl);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	signal(SIGPIPE, SIG_IGN);
	RUN(test_pipelined);
	RUN(test_pipelined_fair);
	return check_done();
}
