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
#endif
#define LANES SIM_LANES
#define NQ SIM_NQ       /* coordinates */
#define NX SIM_CONSTS(NX) /* state [q, dq/dt], 2 NQ */
#define NU SIM_NU       /* inputs */
#define RECORD_SIZE (NX + NU + NX + NQ) /* x, u, x_ref, a_ref */
#define SUMMARY_SIZE (NX + 5)           /* x final, rms e, max |e| after, max |u|, diverged, time */
#define LOOP_CONSTS SIM_CONSTS(CLOSED_LOOP_PREPARE_CONSTS_SIZE)
#define CONTROL_CONSTS SIM_CONSTS(TRACKING_CONTROL_PREPARE_CONSTS_SIZE)
#define PLANT_CONSTS SIM_CONSTS(XDOT_PREPARE_CONSTS_SIZE)
#define REF_CONSTS SIM_CONSTS(REFERENCE_SINUSOID_PREPARE_CONSTS_SIZE)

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
    int noisy[LANES];           /* some std of the lane is > 0 */
    int saturate, any_noisy, any_quiet;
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

/* Standard normal draws of step `step` from the stream starting at key: out [NX]. */
static void normals(uint64_t key, long long step, double *out) {
    int pair;
    for (pair = 0; pair < NX / 2; ++pair) {
        const uint64_t c = (uint64_t)step * (uint64_t)(NX / 2) + (uint64_t)pair;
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

void sim_noise(unsigned long long seed, long long trajectory, long long step, double *out) {
    normals(noise_key(seed, trajectory), step, out);
}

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
static void saturate(const block_effects *fx, double *u, int *clipped) {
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

/* Put one lane's constants (size values) into a lane-minor array. */
static void scatter(double *lane_minor, const double *values, int size, int lane) {
    int i;
    for (i = 0; i < size; ++i) lane_minor[i * LANES + lane] = values[i];
}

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

/* One RK4 stage of the continuous loop with saturation or noise (simulate.h): dx/dt in k and the
 * applied torque in u for the stage state xs and the step's noise. A quiet lane whose torque is
 * within its limit keeps the fused closed_loop's values. */
static void effects_stage(const block_constants *c, const block_effects *fx, const double *xs,
                          const double *noise, const ref_lanes *r, double *k, double *u) {
    double y[NX * LANES], measured_u[NU * LANES], plant_k[NX * LANES];
    int replace[LANES], clipped[LANES];
    int i, j, any = fx->any_noisy;
    if (fx->any_quiet) SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, r->x, r->a, c->loop, k, u);
    if (fx->any_noisy) {
        measure(fx, xs, noise, y);
        SIM_MODEL(tracking_control_prepared_lanes)(LANES, y, r->x, r->a, c->control, measured_u);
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

/* The sampled-data controller's torque with saturation or noise: on the measurement, clipped. */
static void effects_sample(const block_constants *c, const block_effects *fx, const double *x,
                           const double *noise, const ref_lanes *r, double *u) {
    double y[NX * LANES];
    int clipped[LANES];
    if (fx->any_noisy) {
        measure(fx, x, noise, y);
        SIM_MODEL(tracking_control_prepared_lanes)(LANES, y, r->x, r->a, c->control, u);
    } else {
        SIM_MODEL(tracking_control_prepared_lanes)(LANES, x, r->x, r->a, c->control, u);
    }
    if (fx->saturate) saturate(fx, u, clipped);
}

static int cancelled(const sim_control *ctl) { return ctl != NULL && ctl->cancel != NULL && *ctl->cancel; }

static void report(const sim_control *ctl, long long done) {
    if (ctl != NULL && ctl->done != NULL) *ctl->done = done;
}

/* Trajectories first .. first + count - 1, 1 <= count <= LANES, after done_before trajectory-steps
 * of this call; returns how many diverged, or -1 when cancelled. */
static long run_block(const sim_config *cfg, const sim_inputs *in, long first, int count,
                      double *records, double *summaries, const sim_control *ctl,
                      long long done_before) {
    const double h = cfg->dt;
    const long n = cfg->n_steps;
    const long stride = cfg->record_stride;
    const long samples = sim_record_count(cfg);
    const int open_loop = in->torque != NULL;
    const int continuous = !open_loop && cfg->hold_steps <= 0;
    /* saturation or noise: the plain loop's calls are replaced where they act (simulate.h) */
    const int effects = in->tau_max != NULL || in->noise_std != NULL;
    block_constants c;
    block_effects fx;
    ref_lanes r0, rh, r1;
    double x[NX * LANES], xs[NX * LANES], k1[NX * LANES], k2[NX * LANES], k3[NX * LANES], k4[NX * LANES];
    double tau[NU * LANES], held[NU * LANES], unused[NU * LANES];
    double noise[NX * LANES]; /* the measurement noise of the current step or sample */
    double sum_e2[LANES], max_e[LANES], max_tau[LANES], died_at[LANES];
    int alive[LANES], clipped[LANES];
    long k, recorded = 0, n_diverged = 0;
    int i, j, live = count;

    /* also tells the compiler that count - 1, the padding lanes' source, is a lane */
    if (count < 1 || count > LANES) return 0;
    c.sinusoid = in->ref != NULL;
    for (j = 0; j < LANES; ++j) {
        /* padding lanes repeat the block's last trajectory; their results are dropped */
        const long t = first + (j < count ? j : count - 1);
        const double *K = in->K + t * in->K_stride;
        const double *pp = in->p_plant + t * in->p_plant_stride;
        const double *pc = in->p_ctrl + t * in->p_ctrl_stride;
        const double *x0 = in->x0 + t * in->x0_stride;
        double values[LOOP_CONSTS + CONTROL_CONSTS + PLANT_CONSTS + REF_CONSTS];
        SIM_MODEL(closed_loop_prepare)(K, pp, pc, values);
        scatter(c.loop, values, LOOP_CONSTS, j);
        SIM_MODEL(tracking_control_prepare)(K, pc, values);
        scatter(c.control, values, CONTROL_CONSTS, j);
        SIM_MODEL(xdot_prepare)(pp, values);
        scatter(c.plant, values, PLANT_CONSTS, j);
        if (c.sinusoid) {
            SIM_MODEL(reference_sinusoid_prepare)(in->ref + t * in->ref_stride, values);
            scatter(c.ref, values, REF_CONSTS, j);
        }
        for (i = 0; i < NX; ++i) x[i * LANES + j] = x0[i];
        for (i = 0; i < NU; ++i) held[i * LANES + j] = 0.0;
        if (effects) {
            const double *limit = in->tau_max != NULL ? in->tau_max + t * in->tau_max_stride : NULL;
            const double *std = in->noise_std != NULL ? in->noise_std + t * in->noise_std_stride : NULL;
            fx.noisy[j] = 0;
            for (i = 0; i < NU; ++i) fx.tau_max[i * LANES + j] = limit != NULL ? limit[i] : INFINITY;
            for (i = 0; i < NX; ++i) {
                fx.std[i * LANES + j] = std != NULL ? std[i] : 0.0;
                if (fx.std[i * LANES + j] != 0.0) fx.noisy[j] = 1;
            }
            fx.key[j] = noise_key(in->seed, in->trajectory_offset + t);
        }
        sum_e2[j] = max_e[j] = max_tau[j] = 0.0;
        alive[j] = 1;
        died_at[j] = NAN;
    }

    if (effects) {
        fx.saturate = in->tau_max != NULL;
        fx.any_noisy = fx.any_quiet = 0;
        for (i = 0; i < NX * LANES; ++i) noise[i] = 0.0;
        for (j = 0; j < LANES; ++j) {
            fx.any_noisy |= fx.noisy[j];
            fx.any_quiet |= !fx.noisy[j];
        }
    }
    reference_at(in, &c, 0, h, &r0);
    for (k = 0; k <= n; ++k) {
        /* trapezoid weights: the integral of e^2 counts both ends half */
        const double weight = k == 0 || k == n ? 0.5 : 1.0;
        if (k % SIM_POLL_STEPS == 0 && k > 0) {
            if (cancelled(ctl)) return -1;
            report(ctl, done_before + (long long)count * k);
        }
        if (open_loop) {
            /* the given torque of step k, held over the step; padding lanes repeat the last */
            for (j = 0; j < LANES; ++j) {
                const long t = first + (j < count ? j : count - 1);
                const double *row = in->torque + t * in->torque_stride + (long)NU * k;
                for (i = 0; i < NU; ++i) held[i * LANES + j] = row[i];
            }
            if (effects && fx.saturate) saturate(&fx, held, clipped);
            for (j = 0; j < NU * LANES; ++j) tau[j] = held[j];
        } else if (continuous) {
            if (effects) {
                if (fx.any_noisy) draw(&fx, k, noise); /* held over the step's stages */
                effects_stage(&c, &fx, x, noise, &r0, k1, tau);
            } else {
                SIM_MODEL(closed_loop_prepared_lanes)(LANES, x, r0.x, r0.a, c.loop, k1, tau);
            }
        } else {
            /* a digital controller samples every hold_steps steps, t_final included */
            if (k % cfg->hold_steps == 0) {
                if (effects) {
                    if (fx.any_noisy) draw(&fx, k, noise); /* one draw per sample */
                    effects_sample(&c, &fx, x, noise, &r0, held);
                } else {
                    SIM_MODEL(tracking_control_prepared_lanes)(LANES, x, r0.x, r0.a, c.control, held);
                }
            }
            for (j = 0; j < NU * LANES; ++j) tau[j] = held[j];
        }
        for (j = 0; j < count; ++j) {
            double e2 = 0.0;
            int finite_tau = 1;
            if (!alive[j]) continue;
            /* e = q_d - q summed over the joints: e^2 is its squared norm, |e| its largest entry */
            for (i = 0; i < NQ; ++i) {
                const double e = r0.x[i * LANES + j] - x[i * LANES + j];
                e2 += e * e;
                if (k >= cfg->metric_from_step && fabs(e) > max_e[j]) max_e[j] = fabs(e);
            }
            for (i = 0; i < NU; ++i) {
                const double magnitude = fabs(tau[i * LANES + j]);
                if (magnitude > max_tau[j]) max_tau[j] = magnitude;
                if (!(magnitude <= DBL_MAX)) finite_tau = 0;
            }
            sum_e2[j] += weight * e2;
            /* a state within the bound can still overflow e^2 or tau: no metric may be inf or NaN.
               A finite sum keeps every summary finite: sqrt(sum / n) <= max |e| */
            if (!(sum_e2[j] <= DBL_MAX && finite_tau)) {
                alive[j] = 0;
                died_at[j] = (double)k * h;
                --live;
            }
        }
        if (records != NULL && stride > 0 && (k % stride == 0 || k == n)) {
            for (j = 0; j < count; ++j) {
                double *row = records + ((long)j * samples + recorded) * RECORD_SIZE;
                if (!alive[j]) continue;
                for (i = 0; i < NX; ++i) row[i] = x[i * LANES + j];
                for (i = 0; i < NU; ++i) row[NX + i] = tau[i * LANES + j];
                for (i = 0; i < NX; ++i) row[NX + NU + i] = r0.x[i * LANES + j];
                for (i = 0; i < NQ; ++i) row[2 * NX + NU + i] = r0.a[i * LANES + j];
            }
            ++recorded;
        }
        if (k == n) break;

        reference_at(in, &c, 2 * k + 2, h, &r1);
        if (continuous && effects) {
            /* the noise of step k held over its stages */
            reference_at(in, &c, 2 * k + 1, h, &rh);
            axpy(xs, x, 0.5 * h, k1);
            effects_stage(&c, &fx, xs, noise, &rh, k2, unused);
            axpy(xs, x, 0.5 * h, k2);
            effects_stage(&c, &fx, xs, noise, &rh, k3, unused);
            axpy(xs, x, h, k3);
            effects_stage(&c, &fx, xs, noise, &r1, k4, unused);
        } else if (continuous) {
            reference_at(in, &c, 2 * k + 1, h, &rh);
            axpy(xs, x, 0.5 * h, k1);
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, rh.x, rh.a, c.loop, k2, unused);
            axpy(xs, x, 0.5 * h, k2);
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, rh.x, rh.a, c.loop, k3, unused);
            axpy(xs, x, h, k3);
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, r1.x, r1.a, c.loop, k4, unused);
        } else {
            SIM_MODEL(xdot_prepared_lanes)(LANES, x, held, c.plant, k1);
            axpy(xs, x, 0.5 * h, k1);
            SIM_MODEL(xdot_prepared_lanes)(LANES, xs, held, c.plant, k2);
            axpy(xs, x, 0.5 * h, k2);
            SIM_MODEL(xdot_prepared_lanes)(LANES, xs, held, c.plant, k3);
            axpy(xs, x, h, k3);
            SIM_MODEL(xdot_prepared_lanes)(LANES, xs, held, c.plant, k4);
        }
        for (j = 0; j < NX * LANES; ++j) x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        r0 = r1;
        for (j = 0; j < count; ++j) {
            if (alive[j] && diverged(x, j, cfg->bound)) {
                alive[j] = 0;
                died_at[j] = (double)(k + 1) * h;
                --live;
            }
        }
        if (live == 0) break;
        for (j = 0; j < LANES; ++j) {
            /* a dead lane is parked at rest so that it cannot slow the others down */
            if (j >= count ? !alive[count - 1] : !alive[j]) {
                for (i = 0; i < NX; ++i) x[i * LANES + j] = 0.0;
            }
        }
    }

    for (j = 0; j < count; ++j) {
        double *s = summaries + (long)j * SUMMARY_SIZE;
        if (alive[j]) {
            for (i = 0; i < NX; ++i) s[i] = x[i * LANES + j];
            s[NX] = sqrt(sum_e2[j] / (double)n); /* (1/T) h sum = sum / n */
            s[NX + 1] = max_e[j];
            s[NX + 2] = max_tau[j];
            s[NX + 3] = 0.0;
            s[NX + 4] = NAN;
        } else {
            for (i = 0; i < NX + 3; ++i) s[i] = NAN;
            s[NX + 3] = 1.0;
            s[NX + 4] = died_at[j];
            ++n_diverged;
        }
    }
    return n_diverged;
}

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
    long b, n_diverged = 0;
    long long done = 0;
    for (b = 0; b < count; b += LANES) {
        const int lanes = count - b < LANES ? (int)(count - b) : LANES;
        double *rec = records != NULL ? records + b * samples * RECORD_SIZE : NULL;
        long block_diverged;
        if (cancelled(ctl)) return -1;
        block_diverged =
            run_block(cfg, in, first + b, lanes, rec, summaries + b * SUMMARY_SIZE, ctl, done);
        if (block_diverged < 0) return -1;
        n_diverged += block_diverged;
        /* a block whose lanes all diverged stops early: its remaining steps count as done */
        done += (long long)lanes * cfg->n_steps;
        report(ctl, done);
    }
    return n_diverged;
}
