/*
 * test_fuzz_regress — inputs found by the libFuzzer harnesses (tests/fuzz/),
 * rebuilt here byte by byte so that `make test` keeps each fix without clang:
 * every test fails without the fix it names.
 */
#include <stdint.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

#include "lib/crc32.h"
#include "lib/error.h"
#include "proto/rpc.h"
#include "tests/sim/transport.h"
#include "tests/unit/check.h"

static void put32(unsigned char *p, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}

static void put64(unsigned char *p, uint64_t v)
{
	put32(p, (uint32_t)v);
	put32(p + 4, (uint32_t)(v >> 32));
}

static const char *write_file(const char *name, const void *data, size_t size)
{
	static char path[512];
	FILE *f;

	snprintf(path, sizeof(path), "%s/%s", check_tmpdir(), name);
	f = fopen(path, "wb");
	CHECK(f != NULL);
	if (f) {
		CHECK(fwrite(data, 1, size, f) == size);
		fclose(f);
	}
	return path;
}

/*
 * fuzz_transport: a transport.bin header with a good CRC claiming 2^34
 * samples in a 300-byte file made tr_load allocate 256 GiB before reading
 * (ASan: out of memory; without ASan -ENOMEM or, with overcommit, gigabytes
 * of address space). Fix: the sizes are checked against the file first.
 */
static void test_transport_sizes_past_the_file(void)
{
	unsigned char b[300];
	struct transport tr;
	struct vt_err err = { "" };
	const char *path;

	memset(b, 0, sizeof(b));
	memcpy(b, "VTTRANS1", 8);
	put32(b + 8, TR_VERSION);
	put32(b + 12, 256);
	put32(b + 16, 4);  /* width */
	put32(b + 20, 3);  /* height */
	put32(b + 28, 1);  /* n_lights */
	put32(b + 32, 1);  /* n_arc */
	for (int i = 0; i < 4; i++)
		put32(b + 44 + 4 * i, 8); /* monitor sizes */
	put32(b + 60, sizeof(struct tr_sample));
	put64(b + 80, (uint64_t)1 << 34); /* samples: 256 GiB */
	put32(b + 248, vt_crc32(0, b, 248));
	path = write_file("forged-transport.bin", b, sizeof(b));
	CHECK(tr_load(path, &tr, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "truncated") != NULL);
	tr_free(&tr);
}

/*
 * fuzz_rpc: an unknown member whose name is cut at 64 bytes inside a UTF-8
 * character gave an error message that is not UTF-8, so rpc_error_line could
 * not encode the answer (NULL): scannerd logged "out of memory encoding a
 * reply" and dropped the client instead of answering -32600. Fix: the name
 * is cut before the character.
 */
static void test_rpc_unknown_member_cut_in_utf8(void)
{
	char line[256], msg[512];
	struct rpc_request req;
	char *out;
	size_t n = 0;

	/* 63 x 'a' then U+00E9 (2 bytes): byte 64 is the second byte of the e */
	snprintf(line, sizeof(line),
		 "{\"jsonrpc\":\"2.0\",\"method\":\"x\",\"id\":7,\"%.63s\xc3\xa9\":1}",
		 "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa");
	CHECK(rpc_parse_request(line, strlen(line), &req, msg, sizeof(msg)) == RPC_INVALID_REQUEST);
	CHECK(strstr(msg, "unknown member") != NULL);
	out = rpc_error_line(req.id, RPC_INVALID_REQUEST, msg, NULL, &n);
	CHECK(out != NULL && n > 0 && out[n - 1] == '\n');
	free(out);
	rpc_request_free(&req);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_transport_sizes_past_the_file);
	RUN(test_rpc_unknown_member_cut_in_utf8);
	return check_done();
}
