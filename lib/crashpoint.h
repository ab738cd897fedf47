/*
 * crashpoint — named places where a test may kill the process, to prove
 * that a crash there loses nothing (issue 17: crash points; SQLite's crash
 * tests are the model).
 *
 * crash_point("commit.renamed") costs one relaxed load when no test asked
 * for it. With VT_CRASHPOINT=NAME:N in the environment (read once), the
 * N-th passage (N >= 1, counted over all threads) of the point NAME ("any"
 * matches every point) kills the process with SIGKILL: no handler, no
 * atexit, no buffered write reaches the disk, exactly like kill -9.
 * With VT_CRASHPOINT=count, each point's passages are counted and written
 * to stderr at exit ("crashpoint PID NAME N"), so a harness can pick N.
 * Names are string literals; at most CRASH_MAX_POINTS distinct ones.
 */
#ifndef VT_CRASHPOINT_H
#define VT_CRASHPOINT_H

#define CRASH_MAX_POINTS 32

void crash_point(const char *name);

#endif
