/*
 * fuzz — what every libFuzzer harness in tests/fuzz/ shares (README.md there).
 *
 * A harness is one fuzz_NAME.c defining LLVMFuzzerTestOneInput(); it feeds the
 * input to one parser of untrusted bytes and checks the promises that
 * parser's header makes (bounds of a successful parse, a message for a failed
 * one), not only that nothing crashed. A broken promise is FUZZ_CHECK(): it
 * prints why and aborts, which libFuzzer records as a crash with its input.
 *
 * Readers that take a path get the input written to a file in a per-process
 * folder under /dev/shm (else $TMPDIR or /tmp), created on first use and
 * removed at exit. Single-threaded, like libFuzzer's loop.
 */
#ifndef VT_FUZZ_H
#define VT_FUZZ_H

#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "lib/crc32.h"
#include "lib/error.h"
#include "lib/log.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerInitialize(int *argc, char ***argv);

#define FUZZ_CHECK(cond, ...)                                                             \
	do {                                                                              \
		if (!(cond)) {                                                            \
			fprintf(stderr, "%s:%d: invariant broken: %s: ", __FILE__, __LINE__, \
				#cond);                                                   \
			fprintf(stderr, __VA_ARGS__);                                     \
			fputc('\n', stderr);                                              \
			abort();                                                          \
		}                                                                         \
	} while (0)

/* A failed call must say why: a non-empty message, a negative code. */
#define FUZZ_CHECK_ERR(rc, err)                                                           \
	FUZZ_CHECK((rc) < 0 && (err)->msg[0] && memchr((err)->msg, 0, sizeof((err)->msg)), \
		   "rc %d, message \"%.200s\"", (rc), (err)->msg)

/* A fixed char array holds a NUL-terminated string. */
#define FUZZ_STR_OK(arr) (memchr((arr), 0, sizeof(arr)) != NULL)

static char fuzz_dir_path[256];

static inline int fuzz_rm_one(const char *p, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st;
	(void)flag;
	(void)ftw;
	remove(p);
	return 0;
}

static inline void fuzz_dir_remove(void)
{
	if (fuzz_dir_path[0])
		nftw(fuzz_dir_path, fuzz_rm_one, 16, FTW_DEPTH | FTW_PHYS);
}

/* The per-process scratch folder (created once; removed at exit). */
static inline const char *fuzz_dir(void)
{
	if (!fuzz_dir_path[0]) {
		const char *base = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : getenv("TMPDIR");
		snprintf(fuzz_dir_path, sizeof(fuzz_dir_path), "%s/vitrine-fuzz-XXXXXX",
			 base && *base ? base : "/tmp");
		if (!mkdtemp(fuzz_dir_path)) {
			perror("fuzz: mkdtemp");
			abort();
		}
		atexit(fuzz_dir_remove);
	}
	return fuzz_dir_path;
}

/* dir/name with the bytes (replaced); returns the path in a static buffer. */
static inline const char *fuzz_write(const char *name, const void *data, size_t size)
{
	static char path[512];
	const unsigned char *p = data;
	int fd;

	snprintf(path, sizeof(path), "%s/%s", fuzz_dir(), name);
	fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
	if (fd < 0) {
		perror(path);
		abort();
	}
	while (size) {
		ssize_t n = write(fd, p, size);
		if (n < 0 && errno == EINTR)
			continue;
		if (n <= 0) {
			perror(path);
			abort();
		}
		p += n;
		size -= (size_t)n;
	}
	close(fd);
	return path;
}

/* Whole contents of path (caller frees), or NULL; *size its length. */
static inline unsigned char *fuzz_slurp(const char *path, size_t *size)
{
	FILE *f = fopen(path, "rb");
	unsigned char *buf = NULL;
	long n;

	*size = 0;
	if (!f)
		return NULL;
	if (fseek(f, 0, SEEK_END) == 0 && (n = ftell(f)) >= 0 && fseek(f, 0, SEEK_SET) == 0) {
		buf = malloc((size_t)n + 1);
		if (buf && fread(buf, 1, (size_t)n, f) == (size_t)n) {
			*size = (size_t)n;
		} else {
			free(buf);
			buf = NULL;
		}
	}
	fclose(f);
	return buf;
}

static inline uint32_t fuzz_get_u32(const unsigned char *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static inline uint64_t fuzz_get_u64(const unsigned char *p)
{
	return fuzz_get_u32(p) | (uint64_t)fuzz_get_u32(p + 4) << 32;
}

static inline void fuzz_put_u32(unsigned char *p, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}

/* Store at p the CRC-32 of [from, from + len) of buf (if all of it is inside n bytes). */
static inline void fuzz_fix_crc(unsigned char *buf, size_t n, size_t from, size_t len, size_t at)
{
	if (from <= n && len <= n - from && at <= n && n - at >= 4)
		fuzz_put_u32(buf + at, vt_crc32(0, buf + from, len));
}

/* Quiet the library's logging (a torn journal tail warns on every input). */
/*
 * The body of a harness over a CRC-protected binary format: check() the
 * input as given and, if recomputing its CRCs (fix_crcs) changes it, once
 * more, so that the checks behind the CRCs are fuzzed too. Inputs over max
 * bytes are skipped.
 */
static inline void fuzz_with_fixed_crcs(const uint8_t *data, size_t size, size_t max,
					void (*check)(const uint8_t *, size_t),
					void (*fix_crcs)(unsigned char *, size_t))
{
	unsigned char *copy;

	if (size > max)
		return;
	check(data, size);
	copy = malloc(size ? size : 1);
	if (!copy)
		return;
	memcpy(copy, data, size);
	fix_crcs(copy, size);
	if (memcmp(copy, data, size))
		check(copy, size);
	free(copy);
}

static inline void fuzz_quiet(void)
{
	vt_log_set_level(VT_LOG_ERROR);
}

#endif
