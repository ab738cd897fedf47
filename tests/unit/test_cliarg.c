/*
 * Unit tests of lib/cliarg, table-driven: sizes, integers, numbers and lists
 * that must parse (with their values) and the ones that must be refused
 * (signs, garbage, overflow, NaN, infinities, hex, blanks, out of range), each
 * refusal a -VT_EUSAGE naming the option and the text.
 */
#include "tests/unit/check.h"

#include <limits.h>
#include <stdint.h>

#include "lib/cliarg.h"

static void test_size(void)
{
	static const struct {
		const char *s;
		size_t w, h; /* 0: refused */
	} t[] = {
		{ "40x30", 40, 30 },        { "1x1", 1, 1 },           { "16384x16384", 16384, 16384 },
		{ "0640x480", 640, 480 },   { "-1x5", 0, 0 },          { "40x30x2", 0, 0 },
		{ "40x", 0, 0 },            { "x30", 0, 0 },           { "40", 0, 0 },
		{ "", 0, 0 },               { "0x5", 0, 0 },           { "5x0", 0, 0 },
		{ "+40x30", 0, 0 },         { " 40x30", 0, 0 },        { "40 x30", 0, 0 },
		{ "40x30 ", 0, 0 },         { "40X30", 0, 0 },         { "16385x10", 0, 0 },
		{ "18446744073709551617x5", 0, 0 },                    { "4.5x3", 0, 0 },
		{ "40x-30", 0, 0 },         { "0x10x10", 0, 0 },
	};
	for (size_t i = 0; i < sizeof(t) / sizeof(t[0]); i++) {
		struct vt_err err = { "" };
		size_t w = 7, h = 7;
		int rc = cliarg_size("--size", t[i].s, 16384, &w, &h, &err);
		if (t[i].w) {
			CHECK(rc == 0 && w == t[i].w && h == t[i].h);
		} else {
			CHECK(rc == -VT_EUSAGE && w == 7 && h == 7);
			CHECK(strstr(err.msg, "--size") && strstr(err.msg, t[i].s));
			CHECK(strstr(err.msg, "18446744073709551615") == NULL);
		}
		if ((rc == 0) != (t[i].w != 0))
			printf("  size \"%s\": rc %d (%s)\n", t[i].s, rc, err.msg);
	}
	struct vt_err err = { "" };
	size_t w, h;
	CHECK(cliarg_size("--size", NULL, 10, &w, &h, &err) == -VT_EUSAGE);
	CHECK(cliarg_size("--size", "-1x5", 16384, &w, &h, &err) == -VT_EUSAGE);
	printf("  message: %s\n", err.msg);
}

static void test_integers(void)
{
	static const struct {
		const char *s;
		long lo, hi;
		int ok;
		long v;
	} t[] = {
		{ "0", 0, 10, 1, 0 },         { "10", 0, 10, 1, 10 },       { "11", 0, 10, 0, 0 },
		{ "-1", 0, 10, 0, 0 },        { "-1", -5, 10, 1, -1 },      { "-6", -5, 10, 0, 0 },
		{ "+3", 0, 10, 0, 0 },        { "3 ", 0, 10, 0, 0 },        { " 3", 0, 10, 0, 0 },
		{ "3.0", 0, 10, 0, 0 },       { "", 0, 10, 0, 0 },          { "-", -5, 10, 0, 0 },
		{ "0x10", 0, 100, 0, 0 },     { "1e2", 0, 1000, 0, 0 },     { "nan", 0, 10, 0, 0 },
		{ "9223372036854775807", 0, LONG_MAX, 1, LONG_MAX },
		{ "9223372036854775808", 0, LONG_MAX, 0, 0 },
		{ "-9223372036854775808", LONG_MIN, 0, 1, LONG_MIN },
		{ "-9223372036854775809", LONG_MIN, 0, 0, 0 },
		{ "99999999999999999999999", 0, LONG_MAX, 0, 0 },
	};
	for (size_t i = 0; i < sizeof(t) / sizeof(t[0]); i++) {
		struct vt_err err = { "" };
		long v = 42;
		int rc = cliarg_long("--n", t[i].s, t[i].lo, t[i].hi, &v, &err);
		CHECK(t[i].ok ? rc == 0 && v == t[i].v : rc == -VT_EUSAGE && v == 42);
		if (!t[i].ok)
			CHECK(strstr(err.msg, "--n ") != NULL);
		if ((rc == 0) != t[i].ok)
			printf("  long \"%s\" in [%ld, %ld]: rc %d\n", t[i].s, t[i].lo, t[i].hi, rc);
	}
	int iv = 5;
	CHECK(cliarg_int("--threads", "64", 1, 64, &iv, NULL) == 0 && iv == 64);
	CHECK(cliarg_int("--threads", "65", 1, 64, &iv, NULL) == -VT_EUSAGE && iv == 64);
	CHECK(cliarg_int("--threads", "4294967297", 1, 64, &iv, NULL) == -VT_EUSAGE);
	uint64_t u = 3;
	CHECK(cliarg_u64("--seed", "18446744073709551615", UINT64_MAX, &u, NULL) == 0 &&
	      u == UINT64_MAX);
	CHECK(cliarg_u64("--seed", "18446744073709551616", UINT64_MAX, &u, NULL) == -VT_EUSAGE);
	CHECK(cliarg_u64("--seed", "-1", UINT64_MAX, &u, NULL) == -VT_EUSAGE && u == UINT64_MAX);
	CHECK(cliarg_u64("--seed", "", UINT64_MAX, &u, NULL) == -VT_EUSAGE);
}

static void test_numbers(void)
{
	static const struct {
		const char *s;
		int ok;
		double v;
	} t[] = {
		{ "0", 1, 0 },       { "-0.5", 1, -0.5 },  { "+2", 1, 2 },      { ".5", 1, 0.5 },
		{ "5.", 1, 5 },      { "1e2", 1, 100 },    { "1E-2", 1, 0.01 }, { "-1e+3", 1, -1000 },
		{ "nan", 0, 0 },     { "NaN", 0, 0 },      { "-nan", 0, 0 },    { "inf", 0, 0 },
		{ "-inf", 0, 0 },    { "infinity", 0, 0 }, { "0x10", 0, 0 },    { "1e", 0, 0 },
		{ "1e+", 0, 0 },     { ".", 0, 0 },        { "", 0, 0 },        { " 1", 0, 0 },
		{ "1 ", 0, 0 },      { "1,2", 0, 0 },      { "--1", 0, 0 },     { "1e400", 0, 0 },
		{ "1001", 0, 0 },    { "-1001", 0, 0 },    { "1.5.2", 0, 0 },   { "1e2.5", 0, 0 },
	};
	for (size_t i = 0; i < sizeof(t) / sizeof(t[0]); i++) {
		struct vt_err err = { "" };
		double v = 42;
		int rc = cliarg_double("--fov", t[i].s, -1000, 1000, &v, &err);
		CHECK(t[i].ok ? rc == 0 && v == t[i].v : rc == -VT_EUSAGE && v == 42);
		if (!t[i].ok)
			CHECK(strstr(err.msg, "--fov ") != NULL && strstr(err.msg, "[-1000, 1000]"));
		if ((rc == 0) != t[i].ok)
			printf("  number \"%s\": rc %d\n", t[i].s, rc);
	}
}

static void test_lists(void)
{
	static const double lo[3] = { -3600, -90, 1 }, hi[3] = { 3600, 90, 1e6 };
	static const struct {
		const char *s;
		int ok;
	} t[] = {
		{ "30,20,600", 1 },  { "-30.5,0,1e3", 1 }, { "nan,0,600", 0 },   { "0,inf,600", 0 },
		{ "0,0,-inf", 0 },   { "0,0,0", 0 },       { "0,91,600", 0 },    { "0,0", 0 },
		{ "0,0,600,1", 0 },  { "0,0,600,", 0 },    { ",0,600", 0 },      { "0,,600", 0 },
		{ "0, 0,600", 0 },   { "", 0 },            { "0x1,0,600", 0 },
	};
	for (size_t i = 0; i < sizeof(t) / sizeof(t[0]); i++) {
		struct vt_err err = { "" };
		double v[3] = { 7, 7, 7 };
		int rc = cliarg_list("--orbit", t[i].s, 3, lo, hi, "AZ,EL,DIST", v, &err);
		if (t[i].ok) {
			CHECK(rc == 0);
		} else {
			CHECK(rc == -VT_EUSAGE && v[0] == 7 && v[1] == 7 && v[2] == 7);
			CHECK(strstr(err.msg, "--orbit") && strstr(err.msg, "AZ,EL,DIST"));
		}
		if ((rc == 0) != t[i].ok)
			printf("  list \"%s\": rc %d (%s)\n", t[i].s, rc, err.msg);
	}
	struct vt_err err = { "" };
	double v[3];
	CHECK(cliarg_list("--orbit", "30,20,600", 3, lo, hi, NULL, v, &err) == 0);
	CHECK(v[0] == 30 && v[1] == 20 && v[2] == 600);
	CHECK(cliarg_list("--orbit", "nan,0,600", 3, lo, hi, "AZ,EL,DIST", v, &err) == -VT_EUSAGE);
	CHECK(strstr(err.msg, "number 1 must be in [-3600, 3600]") != NULL);
	printf("  message: %s\n", err.msg);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_size);
	RUN(test_integers);
	RUN(test_numbers);
	RUN(test_lists);
	return check_done();
}
