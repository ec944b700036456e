/* Closed-loop (or open-loop) RK4 driver; see simulate.h. Hand-written, compiled with the generated model.c.
 *
 * State and stage values are stored lane-minor (element i of lane j at [i * SIM_LANES + j]),
 * the layout of the generated _lanes functions.
 *
 * The same source serves every model: pendulum/_build_native.py compiles it once per model with
 * SIM_MODEL(name) naming that model's generated functions (pendulum_##name, arm2_##name, ...),
 * SIM_CONSTS(name) its generated size enums, and SIM_NQ, SIM_NU its generated sizes
 * (<PREFIX>_NQ, _NU, _NP of model.h).
 */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "model.h"
#include "simulate.h"

/* Trajectories per block: the vector width of the build (set by pendulum/_build_native.py). */
#ifndef SIM_LANES
#define SIM_LANES 1
#endif
#ifndef SIM_MODEL /* the paper's pendulum, when built without the per-model macros */
#define SIM_MODEL(name) pendulum_##name
#define SIM_CONSTS(name) PENDULUM_##name
#define SIM_NQ PENDULUM_NQ
#define SIM_NU PENDULUM_NU
#define SIM_COMPUTED_TORQUE 1
#endif
#define LANES SIM_LANES
#define NQ SIM_NQ       /* coordinates */
#define NX SIM_CONSTS(NX) /* state [q, dq/dt], 2 NQ */
#define NU SIM_NU       /* inputs */
#define RECORD_SIZE (NX + NU + NX + NQ) /* x, u, x_ref, a_ref */
#define SUMMARY_SIZE (NX + 6) /* x final, rms e, max |e| after, max |u|, diverged, time, rms u */
#define PLANT_CONSTS SIM_CONSTS(XDOT_PREPARE_CONSTS_SIZE)
/* The computed-torque loop needs the generated closed_loop, tracking_control and reference_sinusoid,
 * which an underactuated model has not: pendulum/_build_native.py defines SIM_COMPUTED_TORQUE
 * where they are. Without it the driver has the open loop and the state feedback only. */
#ifdef SIM_COMPUTED_TORQUE
#define LOOP_CONSTS SIM_CONSTS(CLOSED_LOOP_PREPARE_CONSTS_SIZE)
#define CONTROL_CONSTS SIM_CONSTS(TRACKING_CONTROL_PREPARE_CONSTS_SIZE)
#define REF_CONSTS SIM_CONSTS(REFERENCE_SINUSOID_PREPARE_CONSTS_SIZE)
#else
#define LOOP_CONSTS 1
#define CONTROL_CONSTS 1
#define REF_CONSTS 1
#endif

typedef struct {
    double x[NX * LANES]; /* q_d, dq_d/dt */
    double a[NQ * LANES]; /* d2q_d/dt2 */
} ref_lanes;

typedef struct {
    double loop[LOOP_CONSTS * LANES];
    double control[CONTROL_CONSTS * LANES];
    double plant[PLANT_CONSTS * LANES];
    double ref[REF_CONSTS * LANES];
    int sinusoid; /* ref holds sinusoid constants; else the shared table is read */
} block_constants;

/* Saturation and noise of a block (simulate.h); only filled when the inputs ask for either. */
typedef struct {
    double tau_max[NU * LANES]; /* lane-minor; inf where a lane has no limit */
    double std[NX * LANES];     /* lane-minor std of the measured state */
    uint64_t key[LANES];        /* the start of each lane's noise stream */
    /* Lane flags are long, not int: GCC vectorises a loop over four ints with MMX registers and
     * leaves the x87 state dirty (no emms), which breaks later x87 code in the process (LAPACK). */
    long noisy[LANES]; /* some std of the lane is > 0 */
    long saturate, any_noisy, any_quiet;
} block_effects;

int sim_record_size(void) { return RECORD_SIZE; }
int sim_summary_size(void) { return SUMMARY_SIZE; }
int sim_dof(void) { return NQ; }

long sim_record_count(const sim_config *cfg) {
    if (cfg->record_stride <= 0) return 0;
    /* every stride-th step, plus the final step when the stride does not land on it */
    return cfg->n_steps / cfg->record_stride + 1 + (cfg->n_steps % cfg->record_stride != 0);
}

/* ---------------------------------------------------------------- measurement noise */

#define GOLDEN_GAMMA 0x9e3779b97f4a7c15ULL /* SplitMix64's increment, 2^64 / golden ratio */
#define SEED_SALT 0x5851f42d4c957f2dULL   /* keeps seed 0 from starting at a zero key */
#define TWO_PI 6.283185307179586

/* SplitMix64's output function: a bijection of 64-bit words with full avalanche. */
static uint64_t mix64(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

static uint64_t noise_key(unsigned long long seed, long long trajectory) {
    return mix64(mix64((uint64_t)seed ^ SEED_SALT) ^ (uint64_t)trajectory);
}

/* Standard normal draws of step `step` from the stream starting at key: out [2 pairs]. */
static void normal_pairs(uint64_t key, long long step, int pairs, double *out) {
    int pair;
    for (pair = 0; pair < pairs; ++pair) {
        const uint64_t c = (uint64_t)step * (uint64_t)pairs + (uint64_t)pair;
        const uint64_t w1 = mix64(key + GOLDEN_GAMMA * (2 * c + 1));
        const uint64_t w2 = mix64(key + GOLDEN_GAMMA * (2 * c + 2));
        /* 53-bit uniforms: u1 in (0, 1] keeps log finite, u2 in [0, 1) */
        const double u1 = (double)((w1 >> 11) + 1) * 0x1p-53;
        const double u2 = (double)(w2 >> 11) * 0x1p-53;
        const double radius = sqrt(-2.0 * log(u1));
        out[2 * pair] = radius * cos(TWO_PI * u2);
        out[2 * pair + 1] = radius * sin(TWO_PI * u2);
    }
}

/* The measurement noise's draws: out [NX] */
static void normals(uint64_t key, long long step, double *out) { normal_pairs(key, step, NX / 2, out); }

void sim_noise(unsigned long long seed, long long trajectory, long long step, double *out) {
    normals(noise_key(seed, trajectory), step, out);
}

#define TORQUE_STREAM 0xd1b54a32d192ed03ULL /* separates the torque noise from the measurement's */
#define TORQUE_PAIRS ((NU + 1) / 2)

static uint64_t torque_key(uint64_t key) { return mix64(key ^ TORQUE_STREAM); }

void sim_torque_noise(unsigned long long seed, long long trajectory, long long step, double *out) {
    normal_pairs(torque_key(noise_key(seed, trajectory)), step, TORQUE_PAIRS, out);
}

#ifdef SIM_COMPUTED_TORQUE /* the computed-torque loop's effects (simulate_block.h) */
/* The noise n (lane-minor) of every noisy lane at step `step`; the quiet lanes' is not used. */
static void draw(const block_effects *fx, long step, double *noise) {
    double z[NX];
    int i, j;
    for (j = 0; j < LANES; ++j) {
        if (!fx->noisy[j]) continue;
        normals(fx->key[j], step, z);
        for (i = 0; i < NX; ++i) noise[i * LANES + j] = fx->std[i * LANES + j] * z[i];
    }
}

/* What the controllers measure: y = x + n in a noisy lane, x itself (not x + 0) in a quiet one. */
static void measure(const block_effects *fx, const double *x, const double *noise, double *y) {
    int i;
    for (i = 0; i < NX * LANES; ++i) y[i] = fx->noisy[i % LANES] ? x[i] + noise[i] : x[i];
}

/* Clip u to the limits; marks in clipped[j] the lanes whose torque was changed. */
static void saturate(const block_effects *fx, double *u, long *clipped) {
    int i, j;
    for (j = 0; j < LANES; ++j) clipped[j] = 0;
    for (i = 0; i < NU * LANES; ++i) {
        const double limit = fx->tau_max[i];
        if (u[i] > limit) {
            u[i] = limit;
            clipped[i % LANES] = 1;
        } else if (u[i] < -limit) {
            u[i] = -limit;
            clipped[i % LANES] = 1;
        }
    }
}

#endif /* SIM_COMPUTED_TORQUE */

/* Put one lane's constants (size values) into a lane-minor array. */
static void scatter(double *lane_minor, const double *values, int size, int lane) {
    int i;
    for (i = 0; i < size; ++i) lane_minor[i * LANES + lane] = values[i];
}

#ifdef SIM_COMPUTED_TORQUE
/* The reference of every lane at t = half_index * dt / 2. */
static void reference_at(const sim_inputs *in, const block_constants *c, long half_index, double dt,
                         ref_lanes *out) {
    int j;
    if (c->sinusoid) {
        double t[LANES];
        for (j = 0; j < LANES; ++j) t[j] = 0.5 * (double)half_index * dt;
        SIM_MODEL(reference_sinusoid_prepared_lanes)(LANES, t, c->ref, out->x, out->a);
    } else {
        const double *row = in->table + (NX + NQ) * half_index;
        int i;
        for (j = 0; j < LANES; ++j) {
            for (i = 0; i < NX; ++i) out->x[i * LANES + j] = row[i];
            for (i = 0; i < NQ; ++i) out->a[i * LANES + j] = row[NX + i];
        }
    }
}

#endif /* SIM_COMPUTED_TORQUE */

/* xs = x + scale * k, for every state component of every lane. */
static void axpy(double *xs, const double *x, double scale, const double *k) {
    int i;
    for (i = 0; i < NX * LANES; ++i) xs[i] = x[i] + scale * k[i];
}

static int diverged(const double *x, int lane, double bound) {
    int i;
    for (i = 0; i < NX; ++i) {
        /* written so that NaN compares as divergence */
        if (!(fabs(x[i * LANES + lane]) <= bound)) return 1;
    }
    return 0;
}

#ifdef SIM_COMPUTED_TORQUE
/* The generated point function of tracking_control, called through a pointer the compiler cannot
 * see through (see control_lanes). */
typedef void (*point_control)(const double *, const double *, const double *, const double *, double *);
static point_control volatile tracking_control_point = SIM_MODEL(tracking_control_prepared);

/* tracking_control of every lane at the states x, one lane at a time through the generated point
 * function, out of line. Not through its _lanes form, nor inlined: the plain loop's call of the
 * _lanes form stays its only call in this file, so the compiler builds the plain loop exactly as
 * before saturation and noise existed (inlining that call, with the scalar sin), and a scalar
 * evaluation of the same expression here gives a quiet lane the plain loop's torque bit for bit
 * (inlined and vectorised across lanes here, it would use the SIMD sin and differ by an ulp). */
static void control_lanes(const block_constants *c, const double *x, const ref_lanes *r, double *u) {
    int i, j;
    for (j = 0; j < LANES; ++j) {
        double xj[NX], x_ref[NX], a_ref[NQ], consts[CONTROL_CONSTS], uj[NU];
        for (i = 0; i < NX; ++i) {
            xj[i] = x[i * LANES + j];
            x_ref[i] = r->x[i * LANES + j];
        }
        for (i = 0; i < NQ; ++i) a_ref[i] = r->a[i * LANES + j];
        for (i = 0; i < CONTROL_CONSTS; ++i) consts[i] = c->control[i * LANES + j];
        tracking_control_point(xj, x_ref, a_ref, consts, uj);
        for (i = 0; i < NU; ++i) u[i * LANES + j] = uj[i];
    }
}

/* One RK4 stage of the continuous loop with saturation or noise (simulate.h): dx/dt in k and the
 * applied torque in u for the stage state xs and the step's noise. A quiet lane whose torque is
 * within its limit keeps the fused closed_loop's values. */
static void effects_stage(const block_constants *c, const block_effects *fx, const double *xs,
                          const double *noise, const ref_lanes *r, double *k, double *u) {
    double y[NX * LANES], measured_u[NU * LANES], plant_k[NX * LANES];
    long replace[LANES], clipped[LANES], any = fx->any_noisy;
    int i, j;
    if (fx->any_quiet) SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, r->x, r->a, c->loop, k, u);
    if (fx->any_noisy) {
        measure(fx, xs, noise, y);
        control_lanes(c, y, r, measured_u);
        for (i = 0; i < NU * LANES; ++i) {
            if (fx->noisy[i % LANES]) u[i] = measured_u[i];
        }
    }
    for (j = 0; j < LANES; ++j) replace[j] = fx->noisy[j];
    if (fx->saturate) {
        saturate(fx, u, clipped);
        for (j = 0; j < LANES; ++j) {
            replace[j] |= clipped[j];
            any |= clipped[j];
        }
    }
    if (!any) return;
    SIM_MODEL(xdot_prepared_lanes)(LANES, xs, u, c->plant, plant_k);
    for (j = 0; j < LANES; ++j) {
        if (!replace[j]) continue;
        for (i = 0; i < NX; ++i) k[i * LANES + j] = plant_k[i * LANES + j];
    }
}

#endif /* SIM_COMPUTED_TORQUE */

static int cancelled(const sim_control *ctl) { return ctl != NULL && ctl->cancel != NULL && *ctl->cancel; }

static void report(const sim_control *ctl, long long done) {
    if (ctl != NULL && ctl->done != NULL) *ctl->done = done;
}

#include "simulate_lanes.h"

#ifdef SIM_COMPUTED_TORQUE
#define BLOCK_NAME run_block
#define BLOCK_EFFECTS 0
#include "simulate_block.h"
#undef BLOCK_NAME
#undef BLOCK_EFFECTS
#define BLOCK_NAME run_block_effects
#define BLOCK_EFFECTS 1
#include "simulate_block.h"
#undef BLOCK_NAME
#undef BLOCK_EFFECTS
#endif /* SIM_COMPUTED_TORQUE */
#include "simulate_general.h"

int sim_has_computed_torque(void) {
#ifdef SIM_COMPUTED_TORQUE
    return 1;
#else
    return 0;
#endif
}

int sim_has_energy_swingup(void) {
#ifdef SIM_ENERGY_SWINGUP
    return 1;
#else
    return 0;
#endif
}

long sim_work_size(long max_delay) { return max_delay > 0 ? (long)LANES * (max_delay + 1) * NX : 0; }

int sim_build_features(void) {
    int features = 0;
#ifdef PENDULUM_VECTOR_MATH
    features |= SIM_FEATURE_VECTOR_MATH;
#endif
#ifdef PENDULUM_NATIVE_ISA
    features |= SIM_FEATURE_NATIVE_ISA;
#endif
    return features;
}

int sim_lanes(void) { return LANES; }

long sim_run_batch(const sim_config *cfg, const sim_inputs *in, long first, long count,
                   double *records, double *summaries, const sim_control *ctl) {
    const long samples = sim_record_count(cfg);
    /* saturation or noise: the loop that applies them (simulate_block.h) */
    const int effects = in->tau_max != NULL || in->noise_std != NULL;
    /* state feedback, the benchmark's disturbances, or a model without computed torque: the
       general loop (simulate_general.h) */
#ifdef SIM_COMPUTED_TORQUE
    const int general = in->feedback != NULL || (in->disturb != NULL && in->torque != NULL);
#else
    const int general = 1;
#endif
    long b, n_diverged = 0;
    long long done = 0;
    for (b = 0; b < count; b += LANES) {
        const int lanes = count - b < LANES ? (int)(count - b) : LANES;
        double *rec = records != NULL ? records + b * samples * RECORD_SIZE : NULL;
        long block_diverged;
        if (cancelled(ctl)) return -1;
        /* two direct calls: the plain loop is compiled (and inlined) as if it were the only one */
        if (general) {
            block_diverged =
                run_block_general(cfg, in, first + b, lanes, rec, summaries + b * SUMMARY_SIZE, ctl, done);
        }
#ifdef SIM_COMPUTED_TORQUE
        else if (effects) {
            block_diverged =
                run_block_effects(cfg, in, first + b, lanes, rec, summaries + b * SUMMARY_SIZE, ctl, done);
        } else {
            block_diverged = run_block(cfg, in, first + b, lanes, rec, summaries + b * SUMMARY_SIZE, ctl, done);
        }
#else
        (void)effects;
#endif
        if (block_diverged < 0) return -1;
        n_diverged += block_diverged;
        /* a block whose lanes all diverged stops early: its remaining steps count as done */
        done += (long long)lanes * cfg->n_steps;
        report(ctl, done);
    }
    return n_diverged;
}
