/*
 * fuzz_rpc — the control socket's decoders (proto/rpc.h) on one line.
 *
 * The input is one line as rpc_lb_next() hands it over. rpc_parse_request
 * (server side) must either give a request whose method is a non-empty string,
 * params an object and id absent, an integer, a string or null; or an
 * rpc_code with a message and an id to answer with. Either way the answer
 * scannerd sends (rpc_result_line / rpc_error_line) must encode as one line
 * that rpc_parse_response reads back with the same id, code and message: a
 * request must never leave the daemon without an answer it can encode.
 * rpc_parse_response (client side) on the same bytes: a notification with a
 * method, a result, or an error with a code and message; else an error
 * message.
 */
#include "tests/fuzz/fuzz.h"

#include <jansson.h>

#include "proto/rpc.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static bool is_rpc_code(int code)
{
	return code == RPC_PARSE_ERROR || code == RPC_INVALID_REQUEST ||
	       code == RPC_METHOD_NOT_FOUND || code == RPC_INVALID_PARAMS;
}

/* The line scannerd would send must be one '\n'-terminated line that reads back. */
static void check_answer(char *line, size_t n, const json_t *id, int code, const char *msg)
{
	struct rpc_response resp;
	struct vt_err err = { { 0 } };
	int rc;

	FUZZ_CHECK(line != NULL, "the %s answer could not be encoded (msg \"%.200s\")",
		   code ? "error" : "result", msg ? msg : "");
	FUZZ_CHECK(n > 0 && line[n - 1] == '\n' && memchr(line, '\n', n) == line + n - 1,
		   "answer is not one line");
	rc = rpc_parse_response(line, n - 1, &resp, &err);
	FUZZ_CHECK(rc == 0, "own answer refused: %s", err.msg);
	FUZZ_CHECK(!resp.notification, "answer read as a notification");
	if (id && json_is_integer(id))
		FUZZ_CHECK(resp.id == json_integer_value(id), "id %lld came back as %lld",
			   (long long)json_integer_value(id), (long long)resp.id);
	if (code) {
		FUZZ_CHECK(resp.code == code, "code %d came back as %d", code, resp.code);
		FUZZ_CHECK(resp.message && !strcmp(resp.message, msg), "message changed");
	} else {
		FUZZ_CHECK(resp.result != NULL && resp.code == 0, "result lost");
	}
	rpc_response_free(&resp);
	free(line);
}

static void check_request(const char *line, size_t size)
{
	struct rpc_request req;
	char msg[512];
	size_t n = 0;
	int rc;

	memset(msg, 0, sizeof(msg));
	rc = rpc_parse_request(line, size, &req, msg, sizeof(msg));
	if (rc == 0) {
		json_t *m = json_object_get(req.doc, "method");
		FUZZ_CHECK(json_is_object(req.doc), "request is not an object");
		FUZZ_CHECK(req.method && req.method[0] && m && req.method == json_string_value(m),
			   "method");
		FUZZ_CHECK(json_is_object(req.params), "params is not an object");
		FUZZ_CHECK(!req.id || json_is_integer(req.id) || json_is_string(req.id) ||
				   json_is_null(req.id),
			   "id type");
		FUZZ_CHECK(!req.id == !json_object_get(req.doc, "id"), "id presence");
		FUZZ_CHECK(json_object_size(req.doc) <= 4, "unknown members accepted");
		char *out = rpc_result_line(req.id, json_object(), &n);
		check_answer(out, n, req.id, 0, NULL);
	} else {
		FUZZ_CHECK(is_rpc_code(rc), "rc %d is not a JSON-RPC code", rc);
		FUZZ_CHECK(msg[0] && memchr(msg, 0, sizeof(msg)), "error without a message");
		FUZZ_CHECK(req.id != NULL, "no id to answer the error with");
		char *out = rpc_error_line(req.id, rc, msg, NULL, &n);
		check_answer(out, n, req.id, rc, msg);
	}
	rpc_request_free(&req);
}

static void check_response(const char *line, size_t size)
{
	struct rpc_response resp;
	struct vt_err err = { { 0 } };
	int rc = rpc_parse_response(line, size, &resp, &err);

	if (rc == 0) {
		if (resp.notification)
			FUZZ_CHECK(resp.method != NULL, "notification without a method");
		else if (resp.result)
			FUZZ_CHECK(resp.code == 0 && !resp.message, "result and error");
		else
			FUZZ_CHECK(resp.code != 0 && resp.message, "neither result nor error");
	} else {
		FUZZ_CHECK_ERR(rc, &err);
	}
	rpc_response_free(&resp);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	/* rpc_lb_next hands lines over NUL-terminated; keep that promise here */
	char *line = malloc(size + 1);

	if (!line)
		return 0;
	memcpy(line, data, size);
	line[size] = 0;
	check_request(line, size);
	check_response(line, size);
	free(line);
	return 0;
}
