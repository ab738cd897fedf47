/* jobmsg — daemon <-> worker job messages (proto/jobmsg.md). */
#include "proto/jobmsg.h"

#include <string.h>

enum {
	TAG_PID = 1,
	TAG_STAGE = 2,
	TAG_INPUT = 3,
	TAG_OUTPUT = 4,
	TAG_THREADS = 5,
	TAG_STATUS = 6,
	TAG_ELAPSED = 7,
	TAG_MESSAGE = 8,
	TAG_END
};

static const char *const tag_names[TAG_END] = {
	"?", "pid", "stage", "input", "output", "threads", "status", "elapsed_us", "message",
};

/* Bit masks of the tags each type requires and allows. */
#define BIT(t) (1u << (t))
static const unsigned required[4] = {
	0,
	BIT(TAG_PID),
	BIT(TAG_STAGE) | BIT(TAG_INPUT) | BIT(TAG_OUTPUT) | BIT(TAG_THREADS),
	BIT(TAG_STATUS) | BIT(TAG_ELAPSED),
};
static const unsigned allowed[4] = {
	0,
	BIT(TAG_PID),
	BIT(TAG_STAGE) | BIT(TAG_INPUT) | BIT(TAG_OUTPUT) | BIT(TAG_THREADS),
	BIT(TAG_STATUS) | BIT(TAG_ELAPSED) | BIT(TAG_MESSAGE),
};

const char *jm_type_name(enum jm_type t)
{
	switch (t) {
	case JM_HELLO: return "hello";
	case JM_JOB: return "job";
	case JM_RESULT: return "result";
	}
	return "?";
}

static void put16(unsigned char *p, uint32_t v)
{
	p[0] = (unsigned char)v;
	p[1] = (unsigned char)(v >> 8);
}

static void put32(unsigned char *p, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}

static void put64(unsigned char *p, uint64_t v)
{
	for (int i = 0; i < 8; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}

static uint32_t get16(const unsigned char *p) { return (uint32_t)p[0] | (uint32_t)p[1] << 8; }

static uint32_t get32(const unsigned char *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t get64(const unsigned char *p)
{
	uint64_t v = 0;
	for (int i = 7; i >= 0; i--)
		v = v << 8 | p[i];
	return v;
}

static int stage_ok(const char *s, size_t n)
{
	if (n == 0 || n >= JM_MAX_STAGE)
		return 0;
	for (size_t i = 0; i < n; i++)
		if (!((s[i] >= 'a' && s[i] <= 'z') || (s[i] >= '0' && s[i] <= '9') || s[i] == '-'))
			return 0;
	return 1;
}

/* Paths: non-empty, no control characters (so logs and journals stay one line). */
static int path_ok(const char *s, size_t n)
{
	if (n == 0 || n >= JM_MAX_PATH)
		return 0;
	for (size_t i = 0; i < n; i++)
		if ((unsigned char)s[i] < 0x20 || s[i] == 0x7f)
			return 0;
	return 1;
}

struct wbuf {
	unsigned char *p;
	size_t cap, len;
	int overflow;
};

static void field(struct wbuf *w, unsigned tag, const void *v, size_t n)
{
	if (w->overflow || n > 0xffff || w->len + 4 + n > w->cap) {
		w->overflow = 1;
		return;
	}
	put16(w->p + w->len, tag);
	put16(w->p + w->len + 2, (uint32_t)n);
	if (n)
		memcpy(w->p + w->len + 4, v, n);
	w->len += 4 + n;
}

static void field32(struct wbuf *w, unsigned tag, uint32_t v)
{
	unsigned char b[4];
	put32(b, v);
	field(w, tag, b, 4);
}

int jm_encode(const struct jm_msg *m, unsigned char *buf, size_t cap, size_t *len,
	      struct vt_err *err)
{
	struct wbuf w = {buf, cap < JM_MAX_BYTES ? cap : JM_MAX_BYTES, JM_HEADER_BYTES, 0};
	unsigned char b8[8];

	*len = 0;
	if (w.cap < JM_HEADER_BYTES)
		return vt_errf(err, -VT_ERANGE, "job message: buffer of %zu bytes too small", cap);
	switch (m->type) {
	case JM_HELLO:
		field32(&w, TAG_PID, m->pid);
		break;
	case JM_JOB: {
		size_t ns = strnlen(m->stage, JM_MAX_STAGE), ni = strnlen(m->input, JM_MAX_PATH),
		       no = strnlen(m->output, JM_MAX_PATH);
		if (m->job_id == 0)
			return vt_errf(err, -VT_ERANGE, "job message: job id 0");
		if (!stage_ok(m->stage, ns))
			return vt_errf(err, -VT_ERANGE, "job message: stage name \"%.40s\" invalid "
					"(1-31 of [a-z0-9-])", m->stage);
		if (!path_ok(m->input, ni))
			return vt_errf(err, -VT_ERANGE, "job message: input folder empty, too long "
					"(>= %d bytes) or with control characters", JM_MAX_PATH);
		if (!path_ok(m->output, no))
			return vt_errf(err, -VT_ERANGE, "job message: output folder empty, too long "
					"(>= %d bytes) or with control characters", JM_MAX_PATH);
		if (m->threads < 1 || m->threads > 256)
			return vt_errf(err, -VT_ERANGE, "job message: threads %u outside [1, 256]",
				       m->threads);
		field(&w, TAG_STAGE, m->stage, ns);
		field(&w, TAG_INPUT, m->input, ni);
		field(&w, TAG_OUTPUT, m->output, no);
		field32(&w, TAG_THREADS, m->threads);
		break;
	}
	case JM_RESULT: {
		size_t nm = strnlen(m->message, JM_MAX_MESSAGE);
		if (m->job_id == 0)
			return vt_errf(err, -VT_ERANGE, "result message: job id 0");
		if (m->status > 0)
			return vt_errf(err, -VT_ERANGE, "result message: status %d > 0", m->status);
		if (nm >= JM_MAX_MESSAGE)
			nm = JM_MAX_MESSAGE - 1;
		field32(&w, TAG_STATUS, (uint32_t)m->status);
		put64(b8, m->elapsed_us);
		field(&w, TAG_ELAPSED, b8, 8);
		if (nm)
			field(&w, TAG_MESSAGE, m->message, nm);
		break;
	}
	default:
		return vt_errf(err, -VT_ERANGE, "job message: unknown type %d", (int)m->type);
	}
	if (w.overflow)
		return vt_errf(err, -VT_ERANGE, "job message: more than %zu bytes", w.cap);
	put32(buf, JM_MAGIC);
	put16(buf + 4, JM_VERSION);
	put16(buf + 6, (uint32_t)m->type);
	put64(buf + 8, m->job_id);
	put32(buf + 16, (uint32_t)(w.len - JM_HEADER_BYTES));
	*len = w.len;
	return 0;
}

static int copy_str(char *dst, size_t cap, const unsigned char *v, size_t n)
{
	if (n >= cap || memchr(v, 0, n))
		return -1;
	memcpy(dst, v, n);
	dst[n] = 0;
	return 0;
}

int jm_decode(const unsigned char *buf, size_t len, struct jm_msg *m, struct vt_err *err)
{
	unsigned seen = 0;
	uint32_t type, ver, body;
	size_t off;

	memset(m, 0, sizeof(*m));
	if (len < JM_HEADER_BYTES)
		return vt_errf(err, -VT_EFORMAT, "job message: %zu bytes, shorter than the "
				"%u-byte header", len, JM_HEADER_BYTES);
	if (len > JM_MAX_BYTES)
		return vt_errf(err, -VT_EFORMAT, "job message: %zu bytes, more than %u", len,
			       JM_MAX_BYTES);
	if (get32(buf) != JM_MAGIC)
		return vt_errf(err, -VT_EFORMAT, "job message: bad magic 0x%08x", get32(buf));
	ver = get16(buf + 4);
	type = get16(buf + 6);
	if (type >= JM_HELLO && type <= JM_RESULT) {
		m->type = (enum jm_type)type;
		m->job_id = get64(buf + 8);
	}
	if (ver != JM_VERSION)
		return vt_errf(err, -VT_EFORMAT, "job message: version %u not supported (this is %d)",
			       ver, JM_VERSION);
	if (type < JM_HELLO || type > JM_RESULT)
		return vt_errf(err, -VT_EFORMAT, "job message: unknown type %u", type);
	body = get32(buf + 16);
	if (body != len - JM_HEADER_BYTES)
		return vt_errf(err, -VT_EFORMAT, "job message: header says %u body bytes, got %zu",
			       body, len - JM_HEADER_BYTES);
	if ((type == JM_HELLO) != (m->job_id == 0))
		return vt_errf(err, -VT_EFORMAT, "%s message: job id %llu", jm_type_name(m->type),
			       (unsigned long long)m->job_id);
	for (off = JM_HEADER_BYTES; off < len;) {
		uint32_t tag, n;
		const unsigned char *v;
		int bad = 0;
		if (len - off < 4)
			return vt_errf(err, -VT_EFORMAT, "%s message: truncated field at byte %zu",
				       jm_type_name(m->type), off);
		tag = get16(buf + off);
		n = get16(buf + off + 2);
		v = buf + off + 4;
		if (n > len - off - 4)
			return vt_errf(err, -VT_EFORMAT, "%s message: field %u at byte %zu: %u bytes "
					"past the end", jm_type_name(m->type), tag, off, n);
		if (tag == 0 || tag >= TAG_END || !(allowed[type] & BIT(tag)))
			return vt_errf(err, -VT_EFORMAT, "%s message: unexpected field %u at byte %zu",
				       jm_type_name(m->type), tag, off);
		if (seen & BIT(tag))
			return vt_errf(err, -VT_EFORMAT, "%s message: field %s twice",
				       jm_type_name(m->type), tag_names[tag]);
		seen |= BIT(tag);
		switch (tag) {
		case TAG_PID:
		case TAG_THREADS:
		case TAG_STATUS:
			if (n != 4) {
				bad = 1;
				break;
			}
			if (tag == TAG_PID)
				m->pid = get32(v);
			else if (tag == TAG_THREADS)
				m->threads = get32(v);
			else
				m->status = (int32_t)get32(v);
			break;
		case TAG_ELAPSED:
			if (n != 8)
				bad = 1;
			else
				m->elapsed_us = get64(v);
			break;
		case TAG_STAGE:
			bad = copy_str(m->stage, sizeof(m->stage), v, n) ||
			      !stage_ok(m->stage, n);
			break;
		case TAG_INPUT:
			bad = copy_str(m->input, sizeof(m->input), v, n) || !path_ok(m->input, n);
			break;
		case TAG_OUTPUT:
			bad = copy_str(m->output, sizeof(m->output), v, n) || !path_ok(m->output, n);
			break;
		case TAG_MESSAGE:
			bad = copy_str(m->message, sizeof(m->message), v, n);
			break;
		}
		if (bad)
			return vt_errf(err, -VT_EFORMAT, "%s message: field %s (%u bytes) invalid",
				       jm_type_name(m->type), tag_names[tag], n);
		off += 4 + n;
	}
	if ((seen & required[type]) != required[type]) {
		for (unsigned t = 1; t < TAG_END; t++)
			if ((required[type] & BIT(t)) && !(seen & BIT(t)))
				return vt_errf(err, -VT_EFORMAT, "%s message: field %s missing",
					       jm_type_name(m->type), tag_names[t]);
	}
	if (type == JM_JOB && (m->threads < 1 || m->threads > 256))
		return vt_errf(err, -VT_EFORMAT, "job message: threads %u outside [1, 256]",
			       m->threads);
	if (type == JM_RESULT && m->status > 0)
		return vt_errf(err, -VT_EFORMAT, "result message: status %d > 0", m->status);
	return 0;
}
