/* Closed-loop (or open-loop) RK4 driver over the generated model (hand-written, not derived).
 *
 * It calls the generated functions of model.h only, in their _prepare / _prepared_lanes form:
 * constants once per trajectory, then every RK4 stage for SIM_LANES trajectories at once
 * (closed_loop for the continuous loop, tracking_control and xdot for the sampled-data loop,
 * reference_sinusoid for analytic references; xdot alone with a given torque table, open loop).
 * No allocation, no globals.
 *
 * Every trajectory runs in a block of SIM_LANES lanes, the build's vector width (a short block
 * is padded by repeating its last trajectory), and lanes never interact, so a trajectory's result
 * does not depend on which block or thread computed it.
 *
 * Long runs are watched from another thread through a sim_control: the driver reads a cancel flag
 * and publishes its progress every SIM_POLL_STEPS steps of a block and between blocks.
 */
#ifndef PENDULUM_SIMULATE_H
#define PENDULUM_SIMULATE_H

/* The driver is compiled once per model (see simulate.c); for a model of NQ coordinates and NU
 * inputs, one recorded sample is x [2 NQ], u [NU], x_ref [2 NQ], a_ref [NQ] (the pendulum's:
 * theta, dtheta, tau, theta_d, dtheta_d, ddtheta_d) and one summary is the final x [2 NQ],
 * rms_error, max_abs_error_after, max_abs_torque, diverged (0/1), diverged_time (NaN if not),
 * rms_torque; errors are e = q_d - q over all joints (rms of its norm, max of its entries), and
 * rms_torque is the rms of the applied torque's norm (the torque cost of the tuning issue). */
int sim_record_size(void);
int sim_summary_size(void);
int sim_dof(void); /* NQ */
/* Steps of a block between two looks at the cancel flag: 512 steps of 4 lanes take ~70 us. */
enum { SIM_POLL_STEPS = 512 };

typedef struct {
    double dt;              /* step [s] */
    long n_steps;           /* t_final = n_steps * dt */
    long hold_steps;        /* 0: torque evaluated at every RK stage; else held over this many steps */
    long record_stride;     /* record every k-th step (and the last); 0: record nothing */
    long metric_from_step;  /* max |e| counts steps k >= this */
    double bound;           /* a state entry above this in magnitude, or non-finite, is divergence */
} sim_config;

/* Full-state feedback, hand-written over the plant's generated xdot: any model, actuated or not
 * (simulate_general.h). With dx = y (-) x_r, the measured state minus the reference with every
 * wrapped coordinate's difference brought into (-pi, pi], the torque is u = u_r - K dx (then the
 * saturation, response factor and torque noise of the run). A row of LQR is x_eq [NX], u_eq [NU],
 * K [NU NX] (row-major, u_j = u_eq_j - sum_i K[j NX + i] dx_i); a knot of the time-varying table is
 * t, x_ref [NX], u_ref [NU], K [NU NX], knots of strictly increasing t, linearly interpolated in t
 * (the first knot held before t_0, the last after t_last). Each has a stride of 0 (shared) or its
 * row (knots rows) per trajectory.
 *
 * Which law acts: only lqr -> the LQR; only table -> the table (TVLQR); both -> a switch that
 * starts on the table and moves to the LQR when V = dx' S dx < rho (dx about x_eq; S NULL: never
 * on V), back to the table when V > rho_out (inf: latched), and, with lqr_after_table, to the LQR
 * for good from the first update at t >= t_last. The law is chosen at each control update (the
 * step start in continuous control, each sample in sampled-data control) and kept to the next.
 *
 * With energy (nonzero; lqr and S given, the table optional), a third law: the energy-based
 * swing-up through the generated collocated PFL, which recovers a run the LQR has lost. It acts
 * from the start without a table; it takes over from the LQR when V > rho_out (instead of the
 * table), and from the table once t >= t_last with V still >= rho; the LQR again when V < rho_energy (<= rho_out).
 * Its torque is the generated pfl_torque(y, v, p) of the acceleration of the driven coordinate a
 *     v = -kp e_a - kd y[NQ + a] + ke sat((E(y) - E_goal) y[pump_rate]),
 * e_a = y[a] - x_eq[a] (wrapped with energy_wrap), sat the clip to +-pump_limit, E the generated
 * total energy and E_goal the generated goal_energy, all of the law's parameters energy_p (the
 * controller's model). Only a build with those functions has it (sim_has_energy_swingup()); the
 * runtime refuses it elsewhere (the driver would return every trajectory as diverged). */
typedef struct {
    const double *lqr; long lqr_stride;     /* or NULL */
    const double *table; long table_stride; /* or NULL */
    long knots;                             /* >= 1 rows of the table per trajectory */
    const double *S; long S_stride;         /* or NULL: [NX NX] row-major */
    double rho, rho_out;                    /* 0 < rho <= rho_out (inf: latch) */
    long lqr_after_table;
    const long *wrap;                       /* [NQ] nonzero: an angle; NULL: none wrapped */
    long energy;                            /* nonzero: the energy law; 0: off, the fields below unused */
    const double *energy_p; long energy_p_stride; /* [NP] the energy law's model parameters */
    double kp, kd, ke, pump_limit;          /* its gains; pump_limit > 0 */
    double rho_energy;                      /* the level of V that ends it */
    long driven;                            /* a: the driven coordinate, 0 .. NQ - 1 */
    long pump_rate;                         /* the state entry pumped with, 0 .. NX - 1 */
    long energy_wrap;                       /* nonzero: e_a wrapped into (-pi, pi] */
} sim_feedback;

/* What the benchmark's robustness runs add to the loop of a feedback controller or an open-loop
 * torque (each NULL: off, and the run is bitwise the one without it):
 * - torque_noise_std [NU]: Gaussian noise on the applied torque, drawn once per step (held over
 *   its stages) from the trajectory's torque stream (sim_torque_noise);
 * - torque_factor [NU]: the applied torque is factor * commanded (before the noise and the limit);
 *   the applied torque is clip(factor u + std z, +-tau_max);
 * - delay [1] (a long): the controller measures the state of delay steps ago (x_0 before the start),
 *   its measurement noise drawn at that step, held over a step's stages in continuous control;
 *   max_delay >= every delay sizes the per-call ring buffer (sim_control.work);
 * - pulses: n_pulses rows of (t_center, width sigma > 0, amplitude, joint index 0 .. NQ-1) per
 *   trajectory: the generalised force amplitude exp(-(t - t_center)^2 / (2 sigma^2)) on that joint
 *   at every RK stage time, any joint (actuated or not), entering as M(q)^-1 f;
 * - first_order (nonzero): torque_factor is the double-pendulum benchmark's motor response r instead
 *   of a scale: the applied torque is clip(u_last + r (u - u_last) + std z, +-tau_max), u_last the
 *   applied torque of the previous step (its first stage; 0 before the first step);
 * - pulses_held (nonzero): each pulse's force is evaluated at the step's start t_k and held over its
 *   stages (the benchmark's per-step perturbation array) instead of at each stage time. */
typedef struct {
    const double *torque_noise_std; long torque_noise_std_stride;
    const double *torque_factor; long torque_factor_stride;
    const long *delay; long delay_stride;
    long max_delay;
    const double *pulses; long pulses_stride; long n_pulses;
    long first_order;
    long pulses_held;
} sim_disturbances;

/* Scratch doubles a call of sim_run_batch needs (the ring buffer of delayed measurements). */
long sim_work_size(long max_delay);

/* Per-trajectory inputs as rows of arrays; a stride of 0 broadcasts one row to all. */
typedef struct {
    const double *x0;      long x0_stride;      /* [2 NQ] */
    const double *p_plant; long p_plant_stride; /* [NP] the model's parameters */
    const double *p_ctrl;  long p_ctrl_stride;  /* [NP] the controller's model */
    const double *K;       long K_stride;       /* [2 NQ] K1, K2 of each joint */
    const double *ref;     long ref_stride;     /* [4 NQ] sinusoid of each joint (reference_sinusoid) */
    const double *table;   /* or NULL: (2 n_steps + 1) rows of x_ref [2 NQ], a_ref [NQ] at
                              t = j dt / 2, shared by all trajectories; used when ref is NULL */
    const double *torque;  long torque_stride;  /* or NULL (closed loop): open loop, (n_steps + 1)
                              rows of u [NU], row k applied over step k (zero-order hold) and
                              recorded at t = k dt; a stride of 0 shares one table, else
                              (n_steps + 1) NU per trajectory. K, p_ctrl and hold_steps are then
                              unused (K and p_ctrl must still point to valid rows). */
    /* Saturation and measurement noise; both NULL: the plain loop above, bit for bit. */
    const double *tau_max; long tau_max_stride;     /* or NULL: no limit. [NU] |u_i| <= tau_max[i]
                              (> 0, inf: none); the applied, clipped torque is recorded */
    const double *noise_std; long noise_std_stride; /* or NULL: no noise. [2 NQ] std of the noise
                              added to each state entry that the controller measures (>= 0) */
    unsigned long long seed;    /* keys the noise with the global trajectory index and the step */
    long long trajectory_offset; /* global index of trajectory 0 of these rows (>= 0): a slice of
                              a batch run with its offset gets the same noise as in the batch */
    const sim_feedback *feedback;      /* or NULL: computed torque (or the open loop of torque) */
    const sim_disturbances *disturb;   /* or NULL: none of the benchmark's disturbances */
} sim_inputs;

/* How a caller in another thread watches and stops a run. C99 has no atomics: the flag is an
 * int and the counter a long long, both aligned, which 64-bit targets load and store whole; the
 * reader only needs a recent value, not an ordered one. */
typedef struct {
    const volatile int *cancel; /* nonzero: return as soon as possible; NULL: never */
    volatile long long *done;   /* trajectory-steps finished by this call so far, or NULL */
    double *work;               /* sim_work_size(max_delay) doubles of this call, or NULL if 0 */
} sim_control;

/* How this extension was built: SIMD sin/cos from libmvec, instructions of the build machine. */
enum { SIM_FEATURE_VECTOR_MATH = 1, SIM_FEATURE_NATIVE_ISA = 2 };
int sim_build_features(void);
/* Trajectories per block in this build. */
int sim_lanes(void);

/* The standard normal draws of the measurement noise of one trajectory at one step: out [2 NQ],
 * the noise of state entry i is noise_std[i] * out[i]. Counter-based, so any draw is computed on
 * its own: the two words 2c + 1, 2c + 2 of a SplitMix64 stream whose start is a hash of
 * (seed, trajectory), c = step NQ + i / 2, give two uniforms and Box-Muller two normals
 * (entries 2 (i / 2) and 2 (i / 2) + 1). A trajectory's noise depends on nothing else: not on the
 * thread, the block or the lane that computes it, nor on how a batch is cut into calls. */
void sim_noise(unsigned long long seed, long long trajectory, long long step, double *out);
/* The standard normal draws of the torque noise: out [NU + 1], entry i scaled by
 * torque_noise_std[i]; the same generator on a stream of its own (the trajectory's key mixed with
 * a constant), c = step ceil(NU / 2) + i / 2. */
void sim_torque_noise(unsigned long long seed, long long trajectory, long long step, double *out);
/* Whether this build has the computed-torque loop (a model with a motor at every joint). */
int sim_has_computed_torque(void);
/* Whether this build has sim_feedback's energy law (the model generated pfl_torque, energy and
 * goal_energy: the collocated PFL of an acrobot or pendubot). */
int sim_has_energy_swingup(void);

/* Number of recorded samples for a config. */
long sim_record_count(const sim_config *cfg);

/* Run trajectories first .. first + count - 1. records: count * sim_record_count rows of
 * sim_record_size() (or NULL); summaries: count rows of sim_summary_size(); ctl: NULL or how to be
 * watched and stopped. Returns the number of trajectories that diverged, or -1 when cancelled
 * (the outputs are then incomplete). Safe to call concurrently on disjoint ranges.
 *
 * A trajectory diverges when a state entry leaves cfg->bound or becomes non-finite, or when
 * one of its metrics becomes non-finite (e^2 or tau overflowing within the bound). rms_error is
 * sqrt((1/T) int_0^T e^2 dt) by the trapezoid rule on the step grid.
 *
 * Saturation and noise (in->tau_max, in->noise_std): the controller sees x + n, the plant
 * integrates the true x, and every error and metric is of the true x. Continuous control draws n
 * once per step, at step k, and holds it over the step's four RK4 stages; sampled-data control
 * draws it at each sample. A lane whose std row is all zero measures x exactly, and a torque
 * within its limit is not touched. In continuous control such a lane runs the fused closed_loop
 * of the plain loop, and its result is bitwise the one without saturation or noise; otherwise
 * each stage evaluates tracking_control on the measurement, clips it and calls the plant's xdot.
 * In sampled-data control the torque comes from the scalar point function of tracking_control:
 * bitwise the plain loop's where the compiler evaluates that loop's call with the scalar sin (the
 * pendulum, arm3), to an ulp where it uses the SIMD sin (arm2). Inputs that are all none (no
 * limit anywhere, zero std everywhere) are passed as NULL by the runtime: the plain loop.
 *
 * With in->feedback (full-state feedback), an open-loop torque with in->disturb, or in a build
 * without computed torque (sim_has_computed_torque() == 0: only those two), every trajectory runs
 * in the general loop of simulate_general.h; there the recorded reference is the feedback law's
 * x_r(t_k) (a_ref 0), and the errors are taken against it. The runtime refuses a computed-torque
 * closed loop with in->disturb, and (a build without computed torque) a run with neither feedback
 * nor torque; the driver would return every trajectory as diverged. */
long sim_run_batch(const sim_config *cfg, const sim_inputs *in, long first, long count,
                   double *records, double *summaries, const sim_control *ctl);

#endif /* PENDULUM_SIMULATE_H */
