#include "lib/crashpoint.h"

#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

enum mode { MODE_OFF, MODE_KILL, MODE_COUNT };

static pthread_once_t once = PTHREAD_ONCE_INIT;
static atomic_int mode;
static char target[64];
static atomic_ulong target_left;
static pthread_mutex_t count_mu = PTHREAD_MUTEX_INITIALIZER;
static const char *count_name[CRASH_MAX_POINTS];
static unsigned long count_n[CRASH_MAX_POINTS];

static void print_counts(void)
{
	pthread_mutex_lock(&count_mu);
	for (int i = 0; i < CRASH_MAX_POINTS && count_name[i]; i++)
		fprintf(stderr, "crashpoint %d %s %lu\n", (int)getpid(), count_name[i], count_n[i]);
	pthread_mutex_unlock(&count_mu);
}

static void read_env(void)
{
	const char *v = getenv("VT_CRASHPOINT"), *colon;
	char *end;
	unsigned long n;

	if (!v || !*v)
		return;
	if (!strcmp(v, "count")) {
		atexit(print_counts);
		atomic_store(&mode, MODE_COUNT);
		return;
	}
	colon = strrchr(v, ':');
	if (!colon || colon == v || (size_t)(colon - v) >= sizeof(target))
		return;
	n = strtoul(colon + 1, &end, 10);
	if (*end || n == 0)
		return;
	memcpy(target, v, (size_t)(colon - v));
	target[colon - v] = 0;
	atomic_store(&target_left, n);
	atomic_store(&mode, MODE_KILL);
}

static void count(const char *name)
{
	pthread_mutex_lock(&count_mu);
	for (int i = 0; i < CRASH_MAX_POINTS; i++) {
		if (!count_name[i])
			count_name[i] = name;
		if (count_name[i] == name || !strcmp(count_name[i], name)) {
			count_n[i]++;
			break;
		}
	}
	pthread_mutex_unlock(&count_mu);
}

void crash_point(const char *name)
{
	pthread_once(&once, read_env);
	switch (atomic_load_explicit(&mode, memory_order_relaxed)) {
	case MODE_OFF:
		return;
	case MODE_COUNT:
		count(name);
		return;
	case MODE_KILL:
		if (strcmp(target, "any") && strcmp(target, name))
			return;
		if (atomic_fetch_sub(&target_left, 1) == 1) {
			fprintf(stderr, "crashpoint %s: killing pid %d\n", name, (int)getpid());
			kill(getpid(), SIGKILL);
			pause();
		}
		return;
	}
}
