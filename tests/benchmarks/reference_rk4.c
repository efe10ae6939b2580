/*
 * A scalar C reference of the engine's model, for `make bench` (tests/benchmarks/c_reference.py
 * builds and runs it): the distance from the engine to compiled code, measured.
 *
 * The model of bluerov_cli/dynamics.py (closed_loop_rates), written out for one scenario:
 *   kinematics       x' = u cos psi - v sin psi,  y' = u sin psi + v cos psi,  psi' = r
 *   relative velocity nu_r = nu - R(psi)^T v_current
 *   rigid body       (m + m_A) nu' = clip(tau_f, +-limit) - (d_lin + d_quad |nu_r|) nu_r
 *   PID              Simulink's filtered parallel form on the earth-frame error
 *                    e = eta_d - (eta + noise), heading error wrapped to (-pi, pi], set-point
 *                    weights b, c; no anti-windup (the paper's);
 *                    z_i' = e, z_d' = N (Kd (e - (1 - c) r) - z_d),
 *                    u = Kp (e - (1 - b) r) + Ki z_i + z_d'
 *   propulsion       tau_f' = w_f (R(psi)^T u - tau_f) (the yaw moment passes R)
 * integrated by classical RK4 with a fixed step, the inputs (current, noise) held over each
 * step. A step in which a thrust crosses its saturation limit is split at the crossing (secant
 * method), as bluerov_cli/integrate.py does, so that the trajectory is the engine's.
 *
 * With noise, each step draws five standard normals, as the engine does: two innovations of the
 * Gauss-Markov speed and direction of the current and three measurement noises. They come from
 * xoshiro256+ (Blackman and Vigna, https://prng.di.unimi.it/xoshiro256plus.c) seeded by
 * splitmix64, turned into normals by the Box-Muller transform: NOT the engine's generator
 * (Philox4x64-10, its Box-Muller with polynomial log, sin and cos), only a cheap one of the
 * same kind of cost, so that the noisy figure tells what the normals cost.
 *
 * No fast-math and no fused multiply-adds (built with -ffp-contract=off): the same IEEE
 * operations as the engine, in the same order, but cos and sin from the C library (the
 * engine's polynomial is within 2 ulp of them).
 *
 * Usage (the parameters on standard input, whitespace-separated, in the order of
 * c_reference.PARAMETERS):
 *   reference_rk4 bench N_SCENARIOS N_STEPS NOISE    -> "NS_PER_SCENARIO_STEP CHECKSUM"
 *   reference_rk4 trajectory N_STEPS RECORD_EVERY   -> the 15 states at every record, noise-free
 */

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

enum { X, Y, PSI, U, V, R, ZI_X, ZI_Y, ZI_PSI, ZD_X, ZD_Y, ZD_PSI, TF_U, TF_V, TF_R, NS };

#define MAX_SPLITS 6        /* bluerov_cli.integrate.MAX_SPLITS */
#define SECANT_ITERATIONS 3 /* bluerov_cli.integrate.SECANT_ITERATIONS */

typedef struct {
    double inv_inertia[3], d_lin[3], d_quad[3], limit[3];
    double kp[3], ki[3], kd[3], n[3], b[3], c[3], setpoint[3];
    double lowpass;
    double current_speed, current_heading, cv, correlation_time;
    double noise_sigma[3];
    double dt;
    double initial[6];
} Parameters;

typedef struct {
    double current_x, current_y, noise[3];
} Inputs;

static const double TWO_PI = 6.283185307179586;

static double saturate(double value, double limit) {
    if (value > limit) return limit;
    if (value < -limit) return -limit;
    return value;
}

/* bluerov_cli.dynamics.wrap_angle */
static double wrap_angle(double angle) {
    double outside = (double)((angle > M_PI) + (angle <= -M_PI));
    return angle + outside * (TWO_PI * floor(0.5 - angle * (1.0 / TWO_PI)));
}

/* bluerov_cli.pid.pid_step without anti-windup (clamp 0, tracking 0) */
static void pid(double e, double r, double zi, double zd, const Parameters *p, int axis,
                double *dzi, double *dzd, double *command) {
    double integral = p->ki[axis] * zi;
    *dzd = p->n[axis] * (p->kd[axis] * (e - (1.0 - p->c[axis]) * r) - zd);
    *command = p->kp[axis] * (e - (1.0 - p->b[axis]) * r) + integral + *dzd;
    *dzi = e;
}

/* bluerov_cli.dynamics.closed_loop_rates of one scenario */
static void rates(const double *x, const Inputs *in, const Parameters *p, double *dx) {
    double c = cos(x[PSI]), s = sin(x[PSI]);
    double ur = x[U] - (in->current_x * c + in->current_y * s);
    double vr = x[V] - (in->current_y * c - in->current_x * s);
    double rr = x[R];
    double tau_u = saturate(x[TF_U], p->limit[0]);
    double tau_v = saturate(x[TF_V], p->limit[1]);
    double tau_r = saturate(x[TF_R], p->limit[2]);
    dx[U] = (tau_u - (p->d_lin[0] + p->d_quad[0] * fabs(ur)) * ur) * p->inv_inertia[0];
    dx[V] = (tau_v - (p->d_lin[1] + p->d_quad[1] * fabs(vr)) * vr) * p->inv_inertia[1];
    dx[R] = (tau_r - (p->d_lin[2] + p->d_quad[2] * fabs(rr)) * rr) * p->inv_inertia[2];

    double rx = p->setpoint[0], ry = p->setpoint[1], rp = p->setpoint[2];
    double ex = rx - (x[X] + in->noise[0]);
    double ey = ry - (x[Y] + in->noise[1]);
    double ep = wrap_angle(rp - (x[PSI] + in->noise[2]));
    double cmd_x, cmd_y, cmd_p;
    pid(ex, rx, x[ZI_X], x[ZD_X], p, 0, &dx[ZI_X], &dx[ZD_X], &cmd_x);
    pid(ey, ry, x[ZI_Y], x[ZD_Y], p, 1, &dx[ZI_Y], &dx[ZD_Y], &cmd_y);
    pid(ep, rp, x[ZI_PSI], x[ZD_PSI], p, 2, &dx[ZI_PSI], &dx[ZD_PSI], &cmd_p);

    double w_f = p->lowpass;
    dx[X] = x[U] * c - x[V] * s;
    dx[Y] = x[U] * s + x[V] * c;
    dx[PSI] = x[R];
    dx[TF_U] = w_f * ((cmd_x * c + cmd_y * s) - x[TF_U]);
    dx[TF_V] = w_f * ((cmd_y * c - cmd_x * s) - x[TF_V]);
    dx[TF_R] = w_f * (cmd_p - x[TF_R]);
}

/* One classical RK4 step, x + ((k1 + k4) + (k2 + k3) 2) h/6, as the engine orders it. */
static void rk4(const double *x, const Inputs *in, const Parameters *p, double h, double *out) {
    double k1[NS], k2[NS], k3[NS], k4[NS], stage[NS];
    double half = 0.5 * h, sixth = h / 6.0;
    rates(x, in, p, k1);
    for (int i = 0; i < NS; i++) stage[i] = k1[i] * half + x[i];
    rates(stage, in, p, k2);
    for (int i = 0; i < NS; i++) stage[i] = k2[i] * half + x[i];
    rates(stage, in, p, k3);
    for (int i = 0; i < NS; i++) stage[i] = k3[i] * h + x[i];
    rates(stage, in, p, k4);
    for (int i = 0; i < NS; i++)
        out[i] = ((k1[i] + k4[i]) + (k2[i] + k3[i]) * 2.0) * sixth + x[i];
}

/* |tau_f| - limit: its zero crossings are the kinks of the vector field. */
static void margins(const double *x, const Parameters *p, double *g) {
    for (int i = 0; i < 3; i++) g[i] = fabs(x[TF_U + i]) - p->limit[i];
}

static double clip01(double value) { return value < 0.0 ? 0.0 : (value > 1.0 ? 1.0 : value); }

/* bluerov_cli.integrate._split_step for one scenario: the step split at each crossing. */
static void split_step(const double *x, const Inputs *in, const Parameters *p, double dt,
                       double *out) {
    double current[NS], end[NS], trial[NS], g0[3], g1[3], g[3];
    double remaining = dt;
    memcpy(current, x, sizeof current);
    for (int split = 0; split < MAX_SPLITS; split++) {
        rk4(current, in, p, remaining, end);
        margins(current, p, g0);
        margins(end, p, g1);
        int which = 0, crossed = 0;
        double first = INFINITY;
        for (int i = 0; i < 3; i++) {  /* the first kink crossed, as numpy.argmin picks it */
            int cross = (g0[i] > 0) != (g1[i] > 0);
            double linear = cross ? g0[i] / (g0[i] - g1[i]) : INFINITY;
            crossed |= cross;
            if (i == 0 || linear < first) {
                first = linear;
                which = i;
            }
        }
        if (!crossed) {
            memcpy(out, end, sizeof end);
            return;
        }
        double f_prev = 0.0, g_prev = g0[which], fraction = clip01(first);
        for (int it = 0; it < SECANT_ITERATIONS; it++) {
            rk4(current, in, p, fraction * remaining, trial);
            margins(trial, p, g);
            double guess = fraction - g[which] * (fraction - f_prev) / (g[which] - g_prev);
            f_prev = fraction;
            g_prev = g[which];
            if (isfinite(guess)) fraction = clip01(guess);
        }
        rk4(current, in, p, fraction * remaining, trial);
        memcpy(current, trial, sizeof trial);
        remaining = remaining * (1.0 - fraction);
    }
    rk4(current, in, p, remaining, out);
}

/* One step of the run: RK4, redone split at the kink when a thrust crossed its limit. */
static void step(double *x, const Inputs *in, const Parameters *p, int *side) {
    double next[NS], g[3];
    rk4(x, in, p, p->dt, next);
    margins(next, p, g);
    int crossed = 0;
    for (int i = 0; i < 3; i++) crossed |= (g[i] > 0) != side[i];
    if (crossed) {
        split_step(x, in, p, p->dt, next);
        margins(next, p, g);
    }
    for (int i = 0; i < 3; i++) side[i] = g[i] > 0;
    memcpy(x, next, sizeof next);
}

/* xoshiro256+ 1.0 and splitmix64, public domain (https://prng.di.unimi.it/). */
typedef struct { uint64_t s[4]; int has_spare; double spare; } Generator;

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t next_word(Generator *rng) {
    uint64_t *s = rng->s, result = s[0] + s[3], t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

static void seed(Generator *rng, uint64_t value) {
    for (int i = 0; i < 4; i++) {
        uint64_t z = (value += 0x9e3779b97f4a7c15ULL);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        rng->s[i] = z ^ (z >> 31);
    }
    rng->has_spare = 0;
}

/* A standard normal by the Box-Muller transform, the second of each pair kept for the next. */
static double normal(Generator *rng) {
    if (rng->has_spare) {
        rng->has_spare = 0;
        return rng->spare;
    }
    double u1 = 1.0 - (double)(next_word(rng) >> 11) * 0x1.0p-53; /* (0, 1] */
    double u2 = (double)(next_word(rng) >> 11) * 0x1.0p-53;
    double radius = sqrt(-2.0 * log(u1)), angle = TWO_PI * u2;
    rng->spare = radius * sin(angle);
    rng->has_spare = 1;
    return radius * cos(angle);
}

/* The Gauss-Markov current (bluerov_cli.environment.current_step), its deviations d. */
typedef struct { double a, innovation_scale[2], sigma[2], mean[2], deviation[2]; } Current;

static void current_init(Current *cur, const Parameters *p) {
    cur->mean[0] = p->current_speed;
    cur->mean[1] = p->current_heading;
    cur->a = exp(-p->dt / p->correlation_time);
    for (int i = 0; i < 2; i++) {
        cur->sigma[i] = p->cv * fabs(cur->mean[i]);
        cur->innovation_scale[i] = cur->sigma[i] * sqrt(1.0 - cur->a * cur->a);
        cur->deviation[i] = 0.0;
    }
}

/* The inputs of step j; with noise, five normals: the current's two, the measurement's three. */
static void step_inputs(Current *cur, Generator *rng, const Parameters *p, int noisy, long j,
                        Inputs *in) {
    double innovation[2] = {0.0, 0.0};
    if (noisy) {
        for (int i = 0; i < 2; i++)  /* the stationary law at the first step */
            innovation[i] = (j == 0 ? cur->sigma[i] : cur->innovation_scale[i]) * normal(rng);
        for (int i = 0; i < 3; i++) in->noise[i] = normal(rng) * p->noise_sigma[i];
    } else {
        for (int i = 0; i < 3; i++) in->noise[i] = 0.0;
    }
    for (int i = 0; i < 2; i++) cur->deviation[i] = cur->deviation[i] * cur->a + innovation[i];
    double heading = cur->deviation[1] + cur->mean[1], speed = cur->deviation[0] + cur->mean[0];
    in->current_x = cos(heading) * speed;
    in->current_y = sin(heading) * speed;
}

static void initial_state(const Parameters *p, double *x, int *side) {
    memset(x, 0, NS * sizeof *x);
    memcpy(x, p->initial, sizeof p->initial);
    double g[3];
    margins(x, p, g);
    for (int i = 0; i < 3; i++) side[i] = g[i] > 0;
}

static int read_parameters(Parameters *p) {
    double *fields[] = {p->inv_inertia, p->d_lin, p->d_quad, p->limit, p->kp, p->ki, p->kd,
                        p->n, p->b, p->c, p->setpoint};
    for (size_t f = 0; f < sizeof fields / sizeof *fields; f++)
        for (int i = 0; i < 3; i++)
            if (scanf("%lf", &fields[f][i]) != 1) return 0;
    double *scalars[] = {&p->lowpass, &p->current_speed, &p->current_heading, &p->cv,
                         &p->correlation_time, &p->noise_sigma[0], &p->noise_sigma[1],
                         &p->noise_sigma[2], &p->dt};
    for (size_t f = 0; f < sizeof scalars / sizeof *scalars; f++)
        if (scanf("%lf", scalars[f]) != 1) return 0;
    for (int i = 0; i < 6; i++)
        if (scanf("%lf", &p->initial[i]) != 1) return 0;
    return 1;
}

/* N_SCENARIOS of the same parameters (their own streams with noise), scenario by scenario. */
static int bench(const Parameters *p, long n_scenarios, long n_steps, int noisy) {
    double x[NS], checksum = 0.0;
    int side[3];
    struct timespec start, stop;
    clock_gettime(CLOCK_MONOTONIC, &start);
    for (long k = 0; k < n_scenarios; k++) {
        Generator rng;
        Current cur;
        Inputs in;
        seed(&rng, (uint64_t)k);
        current_init(&cur, p);
        initial_state(p, x, side);
        for (long j = 0; j < n_steps; j++) {
            step_inputs(&cur, &rng, p, noisy, j, &in);
            step(x, &in, p, side);
        }
        checksum += x[X] + x[Y]; /* the work is used: nothing optimised away */
    }
    clock_gettime(CLOCK_MONOTONIC, &stop);
    double ns = (stop.tv_sec - start.tv_sec) * 1e9 + (double)(stop.tv_nsec - start.tv_nsec);
    printf("%.6g %.17g\n", ns / ((double)n_scenarios * (double)n_steps), checksum);
    return 0;
}

static void print_state(const double *x) {
    for (int i = 0; i < NS; i++) printf(i ? " %.17g" : "%.17g", x[i]);
    printf("\n");
}

/* The noise-free trajectory: the 15 states at the start and after every RECORD_EVERY steps. */
static int trajectory(const Parameters *p, long n_steps, long record_every) {
    double x[NS];
    int side[3];
    Current cur;
    Inputs in;
    current_init(&cur, p);
    initial_state(p, x, side);
    print_state(x);
    for (long j = 0; j < n_steps; j++) {
        step_inputs(&cur, NULL, p, 0, j, &in);
        step(x, &in, p, side);
        if ((j + 1) % record_every == 0) print_state(x);
    }
    return 0;
}

int main(int argc, char **argv) {
    Parameters p;
    int is_bench = argc == 5 && strcmp(argv[1], "bench") == 0;
    int is_trajectory = argc == 4 && strcmp(argv[1], "trajectory") == 0;
    if (!(is_bench || is_trajectory) || !read_parameters(&p)) {
        fprintf(stderr, "usage: %s bench N_SCENARIOS N_STEPS NOISE | trajectory N_STEPS "
                        "RECORD_EVERY, the parameters on standard input\n", argv[0]);
        return 2;
    }
    if (is_bench) return bench(&p, atol(argv[2]), atol(argv[3]), atoi(argv[4]));
    return trajectory(&p, atol(argv[2]), atol(argv[3]));
}
