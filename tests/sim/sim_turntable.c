#include "tests/sim/sim_turntable.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <netinet/in.h>

#include <modbus.h>

#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/rng.h"

#define FOLLOWING_ERROR_S 0.2   /* modelled: a stalled axis is declared faulty after this */
#define MAX_PHASES 4

struct profile {
	int n;
	double t0;                  /* modelled s */
	double p0, v0;              /* deg, deg/s */
	double dur[MAX_PHASES];     /* s */
	double acc[MAX_PHASES];     /* deg/s^2 */
	double end_t, end_p;
};

enum mode { M_IDLE, M_MOVING, M_SETTLING };
enum kind { K_MOVE, K_HOME, K_STOP };

struct simtt {
	struct simtt_opts o;
	char name[32];
	char endpoint[128];
	modbus_t *ctx;
	modbus_mapping_t *map;
	int listen_fd;              /* TCP; -1 for RTU */
	int port;                   /* TCP port actually bound */
	int pty_master, pty_slave;  /* RTU; -1 for TCP */
	int wake_fd;
	int client[SIMTT_MAX_CLIENTS];
	pthread_t thread;
	bool thread_started;
	uint64_t t_start_ns;

	pthread_mutex_t lock;       /* everything below */
	uint16_t reg[SIMTT_N_REGS]; /* rw registers as written */
	enum mode mode;
	enum kind kind;
	struct profile pr;
	double stall_at;            /* modelled s, INFINITY: not stalling */
	double settle_end;
	double target, err_deg;     /* last MOVE target and its repeatability error */
	double pos;                 /* at rest (IDLE): encoder position, deg */
	double offset;              /* physical angle = pos + offset */
	bool homed, in_position;
	uint16_t fault;
	uint16_t last_cmd, cmd_count;
	uint32_t moves;
	bool stall_on;
	uint64_t silent_until_ns;
	int exc_code, exc_count;
	void (*hook)(void *, double);
	void *hook_ctx;
};

static double model_now(const struct simtt *tt)
{
	return (double)(mono_ns() - tt->t_start_ns) * 1e-9 / tt->o.time_scale;
}

static double sgn(double x) { return x > 0 ? 1 : x < 0 ? -1 : 0; }

static void add_phase(struct profile *pr, double dur, double acc)
{
	if (dur <= 0 || pr->n >= MAX_PHASES)
		return;
	pr->dur[pr->n] = dur;
	pr->acc[pr->n] = acc;
	pr->n++;
}

/* Walk the phases up to t; position and velocity at t. */
static void prof_eval(const struct profile *pr, double t, double *p, double *v)
{
	double pp = pr->p0, vv = pr->v0, left = t - pr->t0;

	if (left <= 0) {
		*p = pp, *v = vv;
		return;
	}
	if (t >= pr->end_t) {
		*p = pr->end_p, *v = 0;
		return;
	}
	for (int i = 0; i < pr->n && left > 0; i++) {
		double d = fmin(left, pr->dur[i]);
		pp += vv * d + 0.5 * pr->acc[i] * d * d;
		vv += pr->acc[i] * d;
		left -= d;
	}
	*p = pp, *v = vv;
}

static void prof_finish(struct profile *pr, double end_p)
{
	double t = pr->t0;
	for (int i = 0; i < pr->n; i++)
		t += pr->dur[i];
	pr->end_t = t;
	pr->end_p = end_p;
}

/* Trapezoidal profile from (p0, v0) at t0 to rest at T. */
static void prof_plan(struct profile *pr, double t0, double p0, double v0, double T, double vm,
		      double a)
{
	memset(pr, 0, sizeof(*pr));
	pr->t0 = t0, pr->p0 = p0, pr->v0 = v0;
	double d = T - p0, stop_d = v0 * fabs(v0) / (2 * a);
	if (v0 != 0 && (sgn(v0) != sgn(d) || fabs(stop_d) > fabs(d))) {
		add_phase(pr, fabs(v0) / a, -sgn(v0) * a);
		p0 += stop_d;
		v0 = 0;
		d = T - p0;
	}
	if (fabs(d) > 1e-12) {
		double s = sgn(d), D = fabs(d), u = v0 * s;
		double vp = sqrt((2 * a * D + u * u) / 2);
		if (vp > vm)
			vp = vm;
		double d1 = (vp * vp - u * u) / (2 * a), d3 = vp * vp / (2 * a);
		double dc = fmax(0, D - d1 - d3);
		add_phase(pr, fabs(vp - u) / a, vp >= u ? s * a : -s * a);
		add_phase(pr, dc / vp, 0);
		add_phase(pr, vp / a, -s * a);
	}
	prof_finish(pr, T);
}

static void prof_stop(struct profile *pr, double t0, double p0, double v0, double a)
{
	memset(pr, 0, sizeof(*pr));
	pr->t0 = t0, pr->p0 = p0, pr->v0 = v0;
	add_phase(pr, fabs(v0) / a, -sgn(v0) * a);
	prof_finish(pr, p0 + v0 * fabs(v0) / (2 * a));
}

double simtt_move_time_s(double distance_deg, double speed_dps, double accel_dps2)
{
	double d = fabs(distance_deg), v = speed_dps, a = accel_dps2;
	if (d < v * v / a)
		return 2 * sqrt(d / a);
	return d / v + v / a;
}

static double max_speed(const struct simtt *tt) { return tt->o.rig.max_speed_dps; }
static double max_accel(const struct simtt *tt) { return tt->o.rig.accel_dps2; }

static uint32_t reg32(const uint16_t *r, int a) { return (uint32_t)r[a] << 16 | r[a + 1]; }

static void put32(uint16_t *r, int a, uint32_t v)
{
	r[a] = (uint16_t)(v >> 16);
	r[a + 1] = (uint16_t)v;
}

static double prof_speed(const struct simtt *tt)
{
	uint32_t v = reg32(tt->reg, SIMTT_REG_SPEED);
	return v ? v / 1000.0 : max_speed(tt);
}

static double prof_accel(const struct simtt *tt)
{
	uint32_t v = reg32(tt->reg, SIMTT_REG_ACCEL);
	return v ? v / 1000.0 : max_accel(tt);
}

/* Bring the model forward to modelled time t (lock held). */
static void advance(struct simtt *tt, double t)
{
	if (tt->mode == M_MOVING && t >= tt->stall_at + FOLLOWING_ERROR_S) {
		double p, v;
		prof_eval(&tt->pr, tt->stall_at, &p, &v);
		tt->pos = p;
		tt->mode = M_IDLE;
		tt->fault = SIMTT_FAULT_STALL;
		return;
	}
	if (tt->mode == M_MOVING && t >= tt->pr.end_t && tt->stall_at >= tt->pr.end_t) {
		tt->pos = tt->pr.end_p;
		if (tt->kind == K_HOME) {
			/* at the index mark, physical angle 0: the encoder is zeroed */
			tt->offset = 0;
			tt->pos = 0;
			tt->homed = true;
			tt->mode = M_IDLE;
		} else if (tt->kind == K_MOVE) {
			tt->mode = M_SETTLING;
			tt->settle_end = tt->pr.end_t + tt->o.rig.settle_ms * 1e-3;
		} else {
			tt->mode = M_IDLE;
		}
	}
	if (tt->mode == M_SETTLING && t >= tt->settle_end) {
		tt->pos = tt->target + tt->err_deg;
		tt->mode = M_IDLE;
		tt->in_position = true;
	}
}

/* Position, velocity at t (after advance). */
static void kinematics(const struct simtt *tt, double t, double *p, double *v)
{
	if (tt->mode == M_MOVING) {
		prof_eval(&tt->pr, fmin(t, tt->stall_at), p, v);
		if (t >= tt->stall_at)
			*v = 0;
	} else if (tt->mode == M_SETTLING) {
		/* converging to the target and its repeatability error */
		double k = (t - tt->pr.end_t) / fmax(1e-9, tt->settle_end - tt->pr.end_t);
		*p = tt->target + tt->err_deg * fmin(1, fmax(0, k));
		*v = 0;
	} else {
		*p = tt->pos, *v = 0;
	}
}

static uint16_t status_bits(const struct simtt *tt)
{
	uint16_t s = 0;
	if (tt->mode == M_MOVING)
		s |= SIMTT_ST_MOVING;
	if (tt->mode == M_MOVING && tt->kind == K_HOME)
		s |= SIMTT_ST_HOMING;
	if (tt->mode == M_SETTLING)
		s |= SIMTT_ST_SETTLING;
	if (tt->in_position)
		s |= SIMTT_ST_IN_POSITION;
	if (tt->homed)
		s |= SIMTT_ST_HOMED;
	if (tt->fault)
		s |= SIMTT_ST_FAULT;
	return s;
}

static void get_state_locked(struct simtt *tt, double t, struct simtt_state *st)
{
	double p, v;
	advance(tt, t);
	kinematics(tt, t, &p, &v);
	st->position_deg = p;
	st->angle_deg = fmod(p + tt->offset, 360.0);
	if (st->angle_deg < 0)
		st->angle_deg += 360.0;
	st->velocity_dps = v;
	st->target_deg = tt->target;
	st->status = status_bits(tt);
	st->fault = tt->fault;
	st->moves = tt->moves;
}

void simtt_get_state(struct simtt *tt, struct simtt_state *st)
{
	pthread_mutex_lock(&tt->lock);
	get_state_locked(tt, model_now(tt), st);
	pthread_mutex_unlock(&tt->lock);
}

/* Fill the read-only registers from the model at t. */
static void refresh_regs(struct simtt *tt, double t)
{
	struct simtt_state st;
	get_state_locked(tt, t, &st);
	uint16_t *r = tt->reg;
	r[SIMTT_REG_DEVICE_ID] = SIMTT_DEVICE_ID;
	r[SIMTT_REG_MAP_VERSION] = 1;
	r[SIMTT_REG_COMMAND] = tt->last_cmd;
	r[SIMTT_REG_CMD_COUNT] = tt->cmd_count;
	put32(r, SIMTT_REG_ACTUAL_POS, (uint32_t)(int32_t)lround(st.position_deg * 1000));
	r[SIMTT_REG_STATUS] = st.status;
	r[SIMTT_REG_FAULT_CODE] = st.fault;
	put32(r, SIMTT_REG_ACTUAL_SPEED, (uint32_t)(int32_t)lround(st.velocity_dps * 1000));
	put32(r, SIMTT_REG_MAX_SPEED, (uint32_t)lround(max_speed(tt) * 1000));
	put32(r, SIMTT_REG_MAX_ACCEL, (uint32_t)lround(max_accel(tt) * 1000));
	r[SIMTT_REG_SETTLE_MS] = (uint16_t)fmin(65535, lround(tt->o.rig.settle_ms));
}

/* Start a profile to T at t from the current state; stalls halfway if armed. */
static void start_profile(struct simtt *tt, double t, double T, double vm, enum kind kind)
{
	double p, v;
	kinematics(tt, t, &p, &v);
	if (tt->mode == M_MOVING && t >= tt->stall_at)
		v = 0;
	if (kind == K_STOP)
		prof_stop(&tt->pr, t, p, v, prof_accel(tt));
	else
		prof_plan(&tt->pr, t, p, v, T, vm, prof_accel(tt));
	tt->kind = kind;
	tt->mode = M_MOVING;
	tt->in_position = false;
	tt->stall_at = INFINITY;
	if (tt->stall_on && kind != K_STOP)
		tt->stall_at = t + 0.5 * (tt->pr.end_t - t);
}

/* Execute a command; true if accepted (lock held, model advanced to t). */
static bool do_command(struct simtt *tt, double t, uint16_t cmd, double *hook_angle)
{
	if (cmd == SIMTT_CMD_CLEAR_FAULT) {
		tt->fault = 0;
		return true;
	}
	if (cmd == SIMTT_CMD_STOP) {
		if (tt->mode == M_MOVING) {
			start_profile(tt, t, 0, 0, K_STOP);
		} else {
			if (tt->mode == M_SETTLING)
				kinematics(tt, t, &tt->pos, &(double){ 0 });
			tt->mode = M_IDLE;
			tt->in_position = false;
		}
		return true;
	}
	if (tt->fault)
		return false;
	if (cmd == SIMTT_CMD_MOVE) {
		if (!tt->homed) {
			tt->fault = SIMTT_FAULT_NOT_HOMED;
			return false;
		}
		double T = (int32_t)reg32(tt->reg, SIMTT_REG_TARGET_POS) / 1000.0;
		tt->target = T;
		tt->moves++;
		struct rng r;
		rng_seed(&r, rng_hash(rng_hash(tt->o.seed, (uint64_t)(int64_t)lround(T * 1000)),
				      tt->moves));
		tt->err_deg = tt->o.rig.position_noise_deg * rng_normal(&r);
		start_profile(tt, t, T, prof_speed(tt), K_MOVE);
		*hook_angle = fmod(fmod(T + tt->offset, 360.0) + 360.0, 360.0);
		return true;
	}
	if (cmd == SIMTT_CMD_HOME) {
		if (tt->mode == M_MOVING)
			return false;
		double p, v;
		kinematics(tt, t, &p, &v);
		double phys = fmod(fmod(p + tt->offset, 360.0) + 360.0, 360.0);
		double dist = phys > 0 ? 360.0 - phys : 0;
		if (dist < 1e-9 || dist > 360)
			dist = 0;
		if (tt->mode == M_SETTLING) {
			tt->pos = p;
			tt->mode = M_IDLE;
		}
		start_profile(tt, t, p + dist, 0.5 * max_speed(tt), K_HOME);
		*hook_angle = 0;
		return true;
	}
	return false;
}

static bool reg_writable(int a)
{
	return a >= SIMTT_REG_TARGET_POS && a <= SIMTT_REG_COMMAND;
}

static uint16_t be16(const uint8_t *p) { return (uint16_t)(p[0] << 8 | p[1]); }

/*
 * Validate and apply a write of n values at addr. Returns 0 or a Modbus
 * exception code; nothing is applied on error.
 */
static int apply_write(struct simtt *tt, double t, int addr, int n, const uint8_t *vals,
		       double *hook_angle)
{
	uint16_t nr[SIMTT_N_REGS];
	bool cmd_written = false;

	if (n < 1 || addr < 0 || addr + n > SIMTT_N_REGS)
		return MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
	memcpy(nr, tt->reg, sizeof(nr));
	for (int i = 0; i < n; i++) {
		int a = addr + i;
		if (!reg_writable(a))
			return MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
		nr[a] = be16(vals + 2 * i);
		if (a == SIMTT_REG_COMMAND)
			cmd_written = true;
	}
	uint32_t sp = reg32(nr, SIMTT_REG_SPEED), ac = reg32(nr, SIMTT_REG_ACCEL);
	bool sp_touched = addr <= SIMTT_REG_SPEED + 1 && addr + n > SIMTT_REG_SPEED;
	bool ac_touched = addr <= SIMTT_REG_ACCEL + 1 && addr + n > SIMTT_REG_ACCEL;
	/* a half-written 32-bit value is checked when both halves are in place,
	 * i.e. at the MOVE that uses it */
	bool sp_whole = addr <= SIMTT_REG_SPEED && addr + n > SIMTT_REG_SPEED + 1;
	bool ac_whole = addr <= SIMTT_REG_ACCEL && addr + n > SIMTT_REG_ACCEL + 1;
	if (((sp_touched && sp_whole) || cmd_written) &&
	    (sp == 0 ? sp_touched : sp > (uint32_t)lround(max_speed(tt) * 1000)))
		return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
	if (((ac_touched && ac_whole) || cmd_written) &&
	    (ac == 0 ? ac_touched : ac > (uint32_t)lround(max_accel(tt) * 1000)))
		return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
	uint16_t cmd = nr[SIMTT_REG_COMMAND];
	if (cmd_written && (cmd < SIMTT_CMD_MOVE || cmd > SIMTT_CMD_CLEAR_FAULT))
		return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
	memcpy(tt->reg, nr, sizeof(nr));
	if (cmd_written) {
		advance(tt, t);
		if (do_command(tt, t, cmd, hook_angle)) {
			tt->last_cmd = cmd;
			tt->cmd_count++;
		}
	}
	return 0;
}

/* Serve one request (already received, length len). */
static void handle_request(struct simtt *tt, const uint8_t *req, int len)
{
	int h = modbus_get_header_length(tt->ctx);
	int unit = req[h - 1], fc = req[h];
	int exc = 0, addr = 0, n = 0;
	double hook_angle = NAN;

	if (len < h + 1 || unit != tt->o.rig.unit)
		return; /* not for us: no answer, as on a shared bus */
	pthread_mutex_lock(&tt->lock);
	uint64_t now_ns = mono_ns();
	if (now_ns < tt->silent_until_ns) {
		pthread_mutex_unlock(&tt->lock);
		return;
	}
	if (tt->exc_count > 0) {
		tt->exc_count--;
		int code = tt->exc_code;
		pthread_mutex_unlock(&tt->lock);
		modbus_reply_exception(tt->ctx, req, (unsigned)code);
		return;
	}
	double t = model_now(tt);
	if (len >= h + 5) {
		addr = be16(req + h + 1);
		n = be16(req + h + 3);
	}
	switch (fc) {
	case MODBUS_FC_READ_HOLDING_REGISTERS:
	case MODBUS_FC_READ_INPUT_REGISTERS:
		if (len < h + 5 || n < 1 || n > MODBUS_MAX_READ_REGISTERS)
			exc = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
		else if (addr + n > SIMTT_N_REGS)
			exc = MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
		break;
	case MODBUS_FC_WRITE_SINGLE_REGISTER:
		if (len < h + 5)
			exc = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
		else
			exc = apply_write(tt, t, addr, 1, req + h + 3, &hook_angle);
		break;
	case MODBUS_FC_WRITE_MULTIPLE_REGISTERS:
		if (len < h + 6 || n < 1 || n > MODBUS_MAX_WRITE_REGISTERS ||
		    req[h + 5] != 2 * n || len < h + 6 + 2 * n)
			exc = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
		else
			exc = apply_write(tt, t, addr, n, req + h + 6, &hook_angle);
		break;
	default:
		exc = MODBUS_EXCEPTION_ILLEGAL_FUNCTION;
	}
	if (!exc) {
		refresh_regs(tt, t);
		memcpy(tt->map->tab_registers, tt->reg, sizeof(tt->reg));
		memcpy(tt->map->tab_input_registers, tt->reg, sizeof(tt->reg));
	}
	void (*hook)(void *, double) = tt->hook;
	void *hook_ctx = tt->hook_ctx;
	pthread_mutex_unlock(&tt->lock);
	if (exc)
		modbus_reply_exception(tt->ctx, req, (unsigned)exc);
	else
		modbus_reply(tt->ctx, req, len, tt->map);
	if (hook && !isnan(hook_angle))
		hook(hook_ctx, hook_angle);
}

static void serve_fd(struct simtt *tt, int fd, bool *close_it)
{
	uint8_t req[MODBUS_RTU_MAX_ADU_LENGTH > MODBUS_TCP_MAX_ADU_LENGTH ?
			    MODBUS_RTU_MAX_ADU_LENGTH : MODBUS_TCP_MAX_ADU_LENGTH];
	modbus_set_socket(tt->ctx, fd);
	int rc = modbus_receive(tt->ctx, req);
	if (rc > 0)
		handle_request(tt, req, rc);
	else if (rc < 0 && tt->listen_fd >= 0)
		*close_it = true;         /* TCP: peer closed or sent garbage */
	else if (rc < 0)
		modbus_flush(tt->ctx);    /* RTU: bad frame; resynchronise */
}

static void *server_thread(void *arg)
{
	struct simtt *tt = arg;
	struct pollfd pfd[2 + SIMTT_MAX_CLIENTS];

	for (;;) {
		int n = 0;
		pfd[n++] = (struct pollfd){ .fd = tt->wake_fd, .events = POLLIN };
		if (tt->listen_fd >= 0)
			pfd[n++] = (struct pollfd){ .fd = tt->listen_fd, .events = POLLIN };
		else
			pfd[n++] = (struct pollfd){ .fd = tt->pty_master, .events = POLLIN };
		for (int i = 0; i < SIMTT_MAX_CLIENTS; i++)
			if (tt->client[i] >= 0)
				pfd[n++] = (struct pollfd){ .fd = tt->client[i], .events = POLLIN };
		if (poll(pfd, (nfds_t)n, -1) < 0) {
			if (errno == EINTR)
				continue;
			vt_error("sim_turntable", "%s: poll: %s", tt->name, strerror(errno));
			break;
		}
		if (pfd[0].revents)
			break;
		if (pfd[1].revents & POLLIN) {
			if (tt->listen_fd >= 0) {
				int c = accept4(tt->listen_fd, NULL, NULL, SOCK_CLOEXEC);
				int slot = -1;
				for (int i = 0; c >= 0 && i < SIMTT_MAX_CLIENTS; i++)
					if (tt->client[i] < 0) {
						slot = i;
						break;
					}
				if (c >= 0 && slot < 0)
					close(c); /* too many clients */
				else if (c >= 0)
					tt->client[slot] = c;
			} else {
				bool dummy = false;
				serve_fd(tt, tt->pty_master, &dummy);
			}
		}
		for (int k = 2; k < n; k++) {
			if (!pfd[k].revents)
				continue;
			bool close_it = (pfd[k].revents & (POLLERR | POLLNVAL)) != 0;
			if (!close_it)
				serve_fd(tt, pfd[k].fd, &close_it);
			if (close_it) {
				for (int i = 0; i < SIMTT_MAX_CLIENTS; i++)
					if (tt->client[i] == pfd[k].fd)
						tt->client[i] = -1;
				close(pfd[k].fd);
			}
		}
	}
	return NULL;
}

static int open_pty(struct simtt *tt, struct vt_err *err)
{
	char path[128];
	struct termios tio;

	tt->pty_master = posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
	if (tt->pty_master < 0)
		return vt_errf(err, -errno, "turntable %s: posix_openpt: %s", tt->name,
			       strerror(errno));
	if (grantpt(tt->pty_master) || unlockpt(tt->pty_master) ||
	    ptsname_r(tt->pty_master, path, sizeof(path)))
		return vt_errf(err, -errno, "turntable %s: pty: %s", tt->name, strerror(errno));
	/* hold the slave open so the master never sees EIO between clients */
	tt->pty_slave = open(path, O_RDWR | O_NOCTTY | O_CLOEXEC);
	if (tt->pty_slave < 0)
		return vt_errf(err, -errno, "turntable %s: open %s: %s", tt->name, path,
			       strerror(errno));
	if (tcgetattr(tt->pty_slave, &tio) == 0) {
		cfmakeraw(&tio);
		tcsetattr(tt->pty_slave, TCSANOW, &tio);
	}
	tt->ctx = modbus_new_rtu(path, 19200, 'N', 8, 1);
	if (!tt->ctx)
		return vt_errf(err, -ENOMEM, "turntable %s: modbus_new_rtu failed", tt->name);
	modbus_set_slave(tt->ctx, tt->o.rig.unit);
	snprintf(tt->endpoint, sizeof(tt->endpoint), "rtu:%s", path);
	return 0;
}

static int open_tcp(struct simtt *tt, struct vt_err *err)
{
	tt->ctx = modbus_new_tcp(tt->o.rig.host, tt->o.rig.port);
	if (!tt->ctx)
		return vt_errf(err, -errno ? -errno : -ENOMEM, "turntable %s: modbus_new_tcp %s:%d: %s",
			       tt->name, tt->o.rig.host, tt->o.rig.port, modbus_strerror(errno));
	tt->listen_fd = modbus_tcp_listen(tt->ctx, SIMTT_MAX_CLIENTS);
	if (tt->listen_fd < 0)
		return vt_errf(err, errno ? -errno : -EIO, "turntable %s: listen on %s:%d: %s",
			       tt->name, tt->o.rig.host, tt->o.rig.port, modbus_strerror(errno));
	fcntl(tt->listen_fd, F_SETFD, FD_CLOEXEC);
	struct sockaddr_in sa;
	socklen_t sl = sizeof(sa);
	if (getsockname(tt->listen_fd, (struct sockaddr *)&sa, &sl) == 0 && sa.sin_family == AF_INET)
		tt->port = ntohs(sa.sin_port);
	snprintf(tt->endpoint, sizeof(tt->endpoint), "tcp:%s:%d", tt->o.rig.host, tt->port);
	return 0;
}

int simtt_start(const struct simtt_opts *o, struct simtt **out, struct vt_err *err)
{
	struct simtt *tt;
	int rc;

	*out = NULL;
	if (!(o->time_scale > 0 && o->time_scale < 1e6) || !(o->rig.max_speed_dps > 0) ||
	    !(o->rig.accel_dps2 > 0) || !(o->rig.settle_ms >= 0) || o->rig.unit < 1 ||
	    o->rig.unit > 247)
		return vt_errf(err, -VT_ECONFIG,
			       "turntable %s: bad options (time scale %g, speed %g, accel %g, unit %d)",
			       o->name ? o->name : "?", o->time_scale, o->rig.max_speed_dps,
			       o->rig.accel_dps2, o->rig.unit);
	tt = calloc(1, sizeof(*tt));
	if (!tt)
		return vt_errf(err, -ENOMEM, "turntable: out of memory");
	tt->o = *o;
	snprintf(tt->name, sizeof(tt->name), "%s", o->name ? o->name : "turntable");
	tt->o.name = tt->name;
	tt->listen_fd = tt->pty_master = tt->pty_slave = -1;
	for (int i = 0; i < SIMTT_MAX_CLIENTS; i++)
		tt->client[i] = -1;
	pthread_mutex_init(&tt->lock, NULL);
	tt->stall_at = INFINITY;
	tt->wake_fd = eventfd(0, EFD_CLOEXEC);
	if (tt->wake_fd < 0) {
		rc = vt_errf(err, -errno, "turntable %s: eventfd: %s", tt->name, strerror(errno));
		goto out_free;
	}
	double pu = o->powerup_deg;
	if (pu < 0 || pu >= 360) {
		struct rng r;
		rng_seed(&r, rng_hash(o->seed, 0x706f776572ull));
		pu = 360.0 * rng_uniform(&r);
	}
	tt->offset = pu;
	tt->map = modbus_mapping_new(0, 0, SIMTT_N_REGS, SIMTT_N_REGS);
	if (!tt->map) {
		rc = vt_errf(err, -ENOMEM, "turntable %s: modbus_mapping_new failed", tt->name);
		goto out_free;
	}
	rc = o->rtu_pty ? open_pty(tt, err) : open_tcp(tt, err);
	if (rc)
		goto out_free;
	tt->t_start_ns = mono_ns();
	pthread_mutex_lock(&tt->lock);
	refresh_regs(tt, 0);
	pthread_mutex_unlock(&tt->lock);
	rc = pthread_create(&tt->thread, NULL, server_thread, tt);
	if (rc) {
		rc = vt_errf(err, -rc, "turntable %s: pthread_create failed", tt->name);
		goto out_free;
	}
	tt->thread_started = true;
	*out = tt;
	return 0;

out_free:
	simtt_stop(tt);
	return rc;
}

void simtt_stop(struct simtt *tt)
{
	if (!tt)
		return;
	if (tt->thread_started) {
		uint64_t one = 1;
		if (write(tt->wake_fd, &one, sizeof(one)) < 0)
			vt_warn("sim_turntable", "%s: wake: %s", tt->name, strerror(errno));
		pthread_join(tt->thread, NULL);
	}
	for (int i = 0; i < SIMTT_MAX_CLIENTS; i++)
		if (tt->client[i] >= 0)
			close(tt->client[i]);
	if (tt->listen_fd >= 0)
		close(tt->listen_fd);
	if (tt->ctx) {
		modbus_set_socket(tt->ctx, -1);
		modbus_free(tt->ctx);
	}
	if (tt->pty_slave >= 0)
		close(tt->pty_slave);
	if (tt->pty_master >= 0)
		close(tt->pty_master);
	if (tt->map)
		modbus_mapping_free(tt->map);
	if (tt->wake_fd >= 0)
		close(tt->wake_fd);
	pthread_mutex_destroy(&tt->lock);
	free(tt);
}

const char *simtt_endpoint(const struct simtt *tt) { return tt->endpoint; }
const char *simtt_name(const struct simtt *tt) { return tt->name; }
int simtt_port(const struct simtt *tt) { return tt->port; }

void simtt_set_move_hook(struct simtt *tt, void (*fn)(void *ctx, double angle_deg), void *ctx)
{
	pthread_mutex_lock(&tt->lock);
	tt->hook = fn;
	tt->hook_ctx = ctx;
	pthread_mutex_unlock(&tt->lock);
}

void simtt_fault_stall(struct simtt *tt, bool on)
{
	pthread_mutex_lock(&tt->lock);
	double t = model_now(tt);
	advance(tt, t);
	tt->stall_on = on;
	if (on && tt->mode == M_MOVING && tt->kind != K_STOP && tt->stall_at > t)
		tt->stall_at = t;
	pthread_mutex_unlock(&tt->lock);
}

void simtt_fault_silent(struct simtt *tt, double seconds)
{
	pthread_mutex_lock(&tt->lock);
	tt->silent_until_ns = seconds > 0 ? mono_ns() + (uint64_t)(seconds * 1e9) : 0;
	pthread_mutex_unlock(&tt->lock);
}

void simtt_fault_exception(struct simtt *tt, int code, int count)
{
	pthread_mutex_lock(&tt->lock);
	tt->exc_code = code >= 1 && code <= 11 ? code : MODBUS_EXCEPTION_SLAVE_OR_SERVER_FAILURE;
	tt->exc_count = count > 0 ? count : 0;
	pthread_mutex_unlock(&tt->lock);
}
