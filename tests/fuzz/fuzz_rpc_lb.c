/*
 * fuzz_rpc_lb — the control socket's bounded line buffer (proto/rpc.h).
 *
 * The input is a script: byte 0 sets the line limit (1..256, so limits are
 * hit), then chunks: a length byte, a mode byte (bit 0: through a pipe and
 * rpc_lb_read, else rpc_lb_feed; bits 1-2: how many lines to take after it,
 * 3 = all), the chunk's bytes. A plain byte string models the buffer. Every
 * line handed out is the model's next line ('\n' and one trailing '\r'
 * stripped, NUL-terminated, no '\n' inside) and no longer than the limit.
 * The buffer is lazy and budgeted (issue 17 B): it looks for '\n' only up to
 * the first complete line, so -E2BIG is reported, by feed, read or next,
 * exactly when the *first* line held (finished or not) is past the limit,
 * and then the connection is dropped as scannerd does; rpc_lb_read reads
 * nothing (-EBUSY) while a complete line waits. The allocation never grows
 * beyond twice what was ever held at once (+ a read's room).
 */
#include "tests/fuzz/fuzz.h"

#include "proto/rpc.h"

static int pipe_fd[2] = { -1, -1 };

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	if (pipe2(pipe_fd, O_NONBLOCK | O_CLOEXEC) < 0) {
		perror("pipe2");
		abort();
	}
	return 0;
}

struct model {
	unsigned char buf[1 << 17];
	size_t len;
};

/* Is the model's first line (or its unfinished tail, if it has no '\n') longer than max? */
static bool model_too_long(const struct model *m, size_t max)
{
	const unsigned char *nl = memchr(m->buf, '\n', m->len);

	return (nl ? (size_t)(nl - m->buf) : m->len) > max;
}

static void take_line(struct rpc_linebuf *lb, struct model *m, bool bounded)
{
	unsigned char *nl = memchr(m->buf, '\n', m->len);
	char *line = NULL;
	size_t len = 0, want;
	int got = rpc_lb_next(lb, &line, &len);

	if (model_too_long(m, lb->max) && (nl || m->len > lb->max)) {
		FUZZ_CHECK(got == -E2BIG, "rpc_lb_next %d with a line past %zu bytes next", got,
			   lb->max);
		return;
	}

	FUZZ_CHECK(got == (nl != NULL), "rpc_lb_next %d with%s a line held", got, nl ? "" : "out");
	if (!got)
		return;
	want = (size_t)(nl - m->buf);
	if (want && m->buf[want - 1] == '\r')
		want--;
	FUZZ_CHECK(len == want && !memcmp(line, m->buf, len), "line of %zu bytes, model %zu", len,
		   want);
	FUZZ_CHECK(line[len] == 0, "line not NUL-terminated");
	FUZZ_CHECK(!bounded || len <= lb->max, "line of %zu bytes past the limit %zu", len, lb->max);
	m->len -= (size_t)(nl - m->buf) + 1;
	memmove(m->buf, nl + 1, m->len);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct model m;
	struct rpc_linebuf lb;
	size_t pos = 1, held_max = 0;
	char drain[512];

	if (size < 1)
		return 0;
	rpc_lb_init(&lb, (size_t)data[0] % 256 + 1);
	m.len = 0;
	while (pos + 2 <= size) {
		size_t n = data[pos], mode = data[pos + 1];
		const uint8_t *chunk = data + pos + 2;
		long rc;

		pos += 2;
		if (n > size - pos)
			n = size - pos;
		pos += n;
		if (m.len + n > sizeof(m.buf))
			break;
		if ((mode & 1) && memchr(m.buf, '\n', m.len) && !model_too_long(&m, lb.max)) {
			/* the budget: nothing is read while a complete line waits */
			rc = rpc_lb_read(&lb, pipe_fd[0]);
			FUZZ_CHECK(rc == -EBUSY, "rpc_lb_read %ld with a line waiting", rc);
			n = 0;
		} else if (mode & 1) {
			if (n && write(pipe_fd[1], chunk, n) != (ssize_t)n)
				abort();
			rc = rpc_lb_read(&lb, pipe_fd[0]);
			FUZZ_CHECK(n ? ((rc > 0 && rc <= (long)n) || rc == -E2BIG) : rc == -EAGAIN,
				   "rpc_lb_read %ld for %zu bytes", rc, n);
			while (read(pipe_fd[0], drain, sizeof(drain)) > 0)
				; /* one read's worth at most: the rest of the chunk is dropped */
			if (rc == -E2BIG) {
				memcpy(m.buf + m.len, chunk, n);
				m.len += n;
				FUZZ_CHECK(model_too_long(&m, lb.max),
					   "rpc_lb_read -E2BIG, but no line past %zu bytes", lb.max);
				break;
			}
			if (rc > 0)
				n = (size_t)rc;
		} else {
			rc = rpc_lb_feed(&lb, chunk, n);
			FUZZ_CHECK(rc == 0 || rc == -E2BIG, "rpc_lb_feed %ld", rc);
		}
		memcpy(m.buf + m.len, chunk, n);
		m.len += n;
		if (m.len > held_max)
			held_max = m.len;
		FUZZ_CHECK(lb.len - lb.start == m.len, "holds %zu bytes, model %zu",
			   lb.len - lb.start, m.len);
		FUZZ_CHECK(lb.cap <= 2 * (held_max + 65536 + 1),
			   "%zu bytes allocated for at most %zu held", lb.cap, held_max);
		FUZZ_CHECK((rc == -E2BIG) == model_too_long(&m, lb.max),
			   "rc %ld, but a line past %zu bytes is%s held", rc, lb.max,
			   rc == -E2BIG ? " not" : "");
		if (rc == -E2BIG)
			break; /* scannerd closes the connection */
		for (size_t k = 0, take = (mode >> 1) & 3; take == 3 || k < take; k++) {
			bool last = !memchr(m.buf, '\n', m.len) || model_too_long(&m, lb.max);
			take_line(&lb, &m, true); /* 0 without a line, -E2BIG at a long one */
			if (last)
				break;
		}
		if (model_too_long(&m, lb.max)) {
			/* the next call says -E2BIG: the connection is closed */
			FUZZ_CHECK(rpc_lb_read(&lb, pipe_fd[0]) == -E2BIG, "no -E2BIG at a long line");
			break;
		}
	}
	while (read(pipe_fd[0], drain, sizeof(drain)) > 0)
		;
	rpc_lb_free(&lb);
	return 0;
}
