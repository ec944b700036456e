/* The general RK4 loop of one block, included by simulate.c (hand-written, not derived): the open
 * loop of a torque table and the full-state feedback of simulate.h's sim_feedback, over the plant's
 * generated xdot (and mass_matrix for torque pulses) alone, so it serves every model, with every
 * effect: saturation, measurement noise, torque noise, the torque response factor, delayed
 * measurements and torque pulses (sim_disturbances). The computed-torque loops of simulate_block.h
 * stay as they were; a computed-torque model's open loop comes here only with a disturbance.
 *
 * Per step k (t_k = k dt), in order:
 * 1. the measurement y_k = x_k + n_k (n_k the noise of step k), pushed into the lane's ring when
 *    it is delayed by d > 0 steps; the controller then sees y_{max(k - d, 0)};
 * 2. at a control update (every step in continuous control, every hold_steps in sampled-data
 *    control) the law is chosen (the switch of sim_feedback: table, LQR or energy law) and,
 *    sampled, evaluated and held;
 * 3. z_k, the torque noise of step k, drawn once and held over the step;
 * 4. each RK4 stage s at its time t_s (t_k, t_k + dt/2 twice, t_k + dt) and state x_s: the
 *    continuous law at x_s + n_k (or the delayed y, held over the step), the applied torque
 *    clip(factor u + std z_k), and dx/dt = xdot(x_s, u) + [0, M(q_s)^-1 f(t_s)] with the pulses f.
 * The recorded torque is the applied one of the first stage; the recorded reference x_ref is the
 * acting law's x_r(t_k) (x_eq, also under the energy law, or the interpolated table; a_ref 0), or the open loop's reference
 * (a computed-torque model's sinusoid or table; zero without one), against which the error
 * metrics are taken (e = x_ref - q, no wrapping). */

#define LQR_ROW (NX + NU + NU * NX) /* x_r, u_r, K */
#define KNOT_ROW (1 + LQR_ROW)      /* t, then a law */
#define PI 3.141592653589793

/* d brought into (-pi, pi]: the difference of two angles. */
static double wrap_angle(double d) { return d - TWO_PI * ceil((d - PI) / TWO_PI); }

typedef struct {
    const double *lqr[LANES];
    const double *table[LANES];
    const double *S[LANES];
    const double *energy_p[LANES]; /* the energy law's parameters, or NULL */
    double goal[LANES];            /* E_goal of energy_p */
    long mode[LANES];   /* 0: the table acts, 1: the LQR, 2: the energy law */
    long cursor[LANES]; /* the table's segment at the last time looked up */
} feedback_lanes;

/* The law of lane j at time t: x_r, u_r, K into law [LQR_ROW] (the LQR's under the energy law:
 * its x_eq is the recorded reference and the PD's goal). */
static void law_at(const sim_feedback *fb, feedback_lanes *f, int j, double t, double *law) {
    const double *rows = f->table[j];
    const long knots = fb->knots;
    int m;
    if (f->mode[j]) {
        for (m = 0; m < LQR_ROW; ++m) law[m] = f->lqr[j][m];
    } else if (knots == 1 || t <= rows[0]) {
        for (m = 0; m < LQR_ROW; ++m) law[m] = rows[1 + m];
    } else if (t >= rows[(knots - 1) * KNOT_ROW]) {
        for (m = 0; m < LQR_ROW; ++m) law[m] = rows[(knots - 1) * KNOT_ROW + 1 + m];
    } else {
        /* t_i <= t < t_{i+1}: times only increase along a run, so the segment only moves on */
        long i = f->cursor[j];
        const double *a, *b;
        double w;
        while (i > 0 && rows[i * KNOT_ROW] > t) --i;
        while (i + 2 < knots && rows[(i + 1) * KNOT_ROW] <= t) ++i;
        f->cursor[j] = i;
        a = rows + i * KNOT_ROW;
        b = a + KNOT_ROW;
        w = (t - a[0]) / (b[0] - a[0]);
        for (m = 0; m < LQR_ROW; ++m) law[m] = a[1 + m] + w * (b[1 + m] - a[1 + m]);
    }
}

/* dx = y (-) x_r: wrapped differences of the angles. */
static void state_error(const sim_feedback *fb, const double *y, const double *x_r, double *dx) {
    int i;
    for (i = 0; i < NX; ++i) {
        dx[i] = y[i] - x_r[i];
        if (i < NQ && fb->wrap != NULL && fb->wrap[i]) dx[i] = wrap_angle(dx[i]);
    }
}

/* u = u_r - K dx of a law at the measurement y: u [NU]. */
static void feedback_torque(const sim_feedback *fb, const double *law, const double *y, double *u) {
    double dx[NX];
    int i, m;
    state_error(fb, y, law, dx);
    for (m = 0; m < NU; ++m) {
        const double *K = law + NX + NU + m * NX;
        double s = 0.0;
        for (i = 0; i < NX; ++i) s += K[i] * dx[i];
        u[m] = law[NX + m] - s;
    }
}

#ifdef SIM_ENERGY_SWINGUP
/* The energy law's torque (sim_feedback) of lane j at the measurement y: u [NU]. */
static void energy_torque(const sim_feedback *fb, const feedback_lanes *f, int j, const double *y, double *u) {
    const long a = fb->driven;
    double E[3], pump, e, v;
    SIM_MODEL(energy)(y, f->energy_p[j], E);
    pump = (E[2] - f->goal[j]) * y[fb->pump_rate];
    if (pump < -fb->pump_limit) pump = -fb->pump_limit;
    if (pump > fb->pump_limit) pump = fb->pump_limit;
    e = y[a] - f->lqr[j][a];
    if (fb->energy_wrap) e = wrap_angle(e);
    v = -fb->kp * e - fb->kd * y[NQ + a] + fb->ke * pump;
    SIM_MODEL(pfl_torque)(y, &v, f->energy_p[j], u);
}
#endif

/* The torque of lane j's acting law at time t and the measurement y: u [NU]. */
static void lane_torque(const sim_feedback *fb, feedback_lanes *f, int j, double t, const double *y, double *u) {
    double law[LQR_ROW];
#ifdef SIM_ENERGY_SWINGUP
    if (f->mode[j] == 2) {
        energy_torque(fb, f, j, y, u);
        return;
    }
#endif
    law_at(fb, f, j, t, law);
    feedback_torque(fb, law, y, u);
}

/* The switch of lane j at a control update at time t with the measurement y [NX]. */
static void choose_law(const sim_feedback *fb, feedback_lanes *f, int j, double t, const double *y) {
    if (f->lqr[j] == NULL) {
        f->mode[j] = 0;
    } else if (f->table[j] == NULL && !fb->energy) {
        f->mode[j] = 1;
    } else if (fb->lqr_after_table && t >= f->table[j][(fb->knots - 1) * KNOT_ROW]) {
        f->mode[j] = 1;
    } else if (f->S[j] != NULL) {
        double dx[NX], V = 0.0;
        int i, l;
        state_error(fb, y, f->lqr[j], dx);
        for (i = 0; i < NX; ++i) {
            double s = 0.0;
            for (l = 0; l < NX; ++l) s += f->S[j][i * NX + l] * dx[l];
            V += dx[i] * s;
        }
        /* without the energy law the mode is 0 or 1: the two-law switch as it always was */
        if (f->mode[j] == 0 && V < fb->rho) {
            f->mode[j] = 1;
        } else if (f->mode[j] == 2 && V < fb->rho_energy) {
            f->mode[j] = 1;
        } else if (f->mode[j] == 1 && V > fb->rho_out) {
            f->mode[j] = fb->energy ? 2 : 0;
        } else if (f->mode[j] == 0 && fb->energy && t >= f->table[j][(fb->knots - 1) * KNOT_ROW]) {
            f->mode[j] = 2; /* the table has ended outside the ellipsoid */
        }
    }
}

/* The block's effects and disturbances, lane-minor where per entry. */
typedef struct {
    double tau_max[NU * LANES];
    double std[NX * LANES];
    double torque_std[NU * LANES];
    double factor[NU * LANES];
    double last[NU * LANES]; /* first_order: the previous step's applied torque */
    uint64_t key[LANES], torque_key[LANES];
    long noisy[LANES], torque_noisy[LANES], delay[LANES];
    const double *pulses[LANES];
    const double *p[LANES]; /* the plant's parameters, for M(q) */
    long saturate, any_noisy, any_torque_noisy, any_delay, scaled, first_order;
} general_effects;

/* The applied torque u (lane-minor) of the commanded one: clip(factor cmd + std z), or with
 * first_order clip(last + factor (cmd - last) + std z). */
static void applied_torque(const general_effects *g, const double *cmd, const double *z, double *u) {
    int i;
    for (i = 0; i < NU * LANES; ++i) {
        double v = cmd[i];
        if (g->first_order) {
            v = g->last[i] + g->factor[i] * (v - g->last[i]);
        } else if (g->scaled) {
            v = g->factor[i] * v;
        }
        if (g->torque_noisy[i % LANES]) v = v + z[i];
        if (g->saturate) {
            const double limit = g->tau_max[i];
            if (v > limit) {
                v = limit;
            } else if (v < -limit) {
                v = -limit;
            }
        }
        u[i] = v;
    }
}

/* k += [0, M(q)^-1 f(t)] for the torque pulses of every lane at the stage state xs. */
static void add_pulses(const sim_disturbances *ds, const general_effects *g, double t, const double *xs,
                       double *k) {
    int i, j, r, c;
    long m;
    for (j = 0; j < LANES; ++j) {
        double q[NQ], M[NQ * NQ], f[NQ], a[NQ];
        for (i = 0; i < NQ; ++i) {
            q[i] = xs[i * LANES + j];
            f[i] = 0.0;
        }
        for (m = 0; m < ds->n_pulses; ++m) {
            const double *pulse = g->pulses[j] + 4 * m;
            const double d = (t - pulse[0]) / pulse[1];
            f[(int)pulse[3]] += pulse[2] * exp(-0.5 * d * d);
        }
        SIM_MODEL(mass_matrix)(q, g->p[j], M);
        /* M is symmetric positive definite: elimination without pivoting */
        for (c = 0; c < NQ; ++c) {
            for (r = c + 1; r < NQ; ++r) {
                const double factor = M[r * NQ + c] / M[c * NQ + c];
                for (i = c; i < NQ; ++i) M[r * NQ + i] -= factor * M[c * NQ + i];
                f[r] -= factor * f[c];
            }
        }
        for (r = NQ - 1; r >= 0; --r) {
            double s = f[r];
            for (c = r + 1; c < NQ; ++c) s -= M[r * NQ + c] * a[c];
            a[r] = s / M[r * NQ + r];
        }
        for (i = 0; i < NQ; ++i) k[(NQ + i) * LANES + j] += a[i];
    }
}

/* The measurement noise n (lane-minor) of every noisy lane at step `step`. */
static void general_draw(const general_effects *g, long step, double *noise) {
    double w[NX];
    int i, j;
    for (j = 0; j < LANES; ++j) {
        if (!g->noisy[j]) continue;
        normals(g->key[j], step, w);
        for (i = 0; i < NX; ++i) noise[i * LANES + j] = g->std[i * LANES + j] * w[i];
    }
}

/* The torque noise std z (lane-minor) of every lane with torque noise at step `step`. */
static void general_torque_draw(const general_effects *g, long step, double *z) {
    double w[2 * TORQUE_PAIRS];
    int i, j;
    for (j = 0; j < LANES; ++j) {
        if (!g->torque_noisy[j]) continue;
        normal_pairs(g->torque_key[j], step, TORQUE_PAIRS, w);
        for (i = 0; i < NU; ++i) z[i * LANES + j] = g->torque_std[i * LANES + j] * w[i];
    }
}

/* y = x + n in a noisy lane, x in a quiet one; a delayed lane keeps the y of its ring. */
static void general_measure(const general_effects *g, const double *x, const double *noise, double *y) {
    int i;
    for (i = 0; i < NX * LANES; ++i) {
        const int j = i % LANES;
        if (g->delay[j]) continue;
        y[i] = g->noisy[j] ? x[i] + noise[i] : x[i];
    }
}

/* One RK4 stage at state xs and time t: the continuous law (or the held command), the applied
 * torque u, and dx/dt in k with the pulses. */
static void general_stage(const sim_feedback *fb, feedback_lanes *f, const general_effects *g,
                          const sim_disturbances *ds, int continuous, const double *plant, const double *xs,
                          const double *noise, double *y, double t, double t_step, const double *held,
                          const double *z, double *k, double *u) {
    double command[NU * LANES];
    int i, j;
    if (continuous) {
        general_measure(g, xs, noise, y);
        for (j = 0; j < LANES; ++j) {
            double yj[NX], uj[NU];
            for (i = 0; i < NX; ++i) yj[i] = y[i * LANES + j];
            lane_torque(fb, f, j, t, yj, uj);
            for (i = 0; i < NU; ++i) command[i * LANES + j] = uj[i];
        }
    } else {
        for (i = 0; i < NU * LANES; ++i) command[i] = held[i];
    }
    applied_torque(g, command, z, u);
    SIM_MODEL(xdot_prepared_lanes)(LANES, xs, u, plant, k);
    if (ds != NULL && ds->pulses != NULL && ds->n_pulses > 0) add_pulses(ds, g, ds->pulses_held ? t_step : t, xs, k);
}

/* Trajectories first .. first + count - 1 (1 <= count <= LANES); see simulate_block.h. */
static long run_block_general(const sim_config *cfg, const sim_inputs *in, long first, int count,
                              double *records, double *summaries, const sim_control *ctl,
                              long long done_before) {
    const double h = cfg->dt;
    const long n = cfg->n_steps;
    const long samples = sim_record_count(cfg);
    const sim_feedback *fb = in->feedback;
    const sim_disturbances *ds = in->disturb;
    const int open_loop = in->torque != NULL;
    const int continuous = !open_loop && cfg->hold_steps <= 0;
    const long hold = cfg->hold_steps > 0 ? cfg->hold_steps : 1;
    const long ring = ds != NULL && ds->max_delay > 0 && ctl != NULL && ctl->work != NULL ? ds->max_delay + 1 : 0;
    double *history = ring ? ctl->work : NULL; /* lane j, step m: history[(j ring + m % ring) NX] */
    double plant[PLANT_CONSTS * LANES];
    general_effects g;
    feedback_lanes f;
    double x[NX * LANES], xs[NX * LANES], k1[NX * LANES], k2[NX * LANES], k3[NX * LANES], k4[NX * LANES];
    double noise[NX * LANES], y[NX * LANES], z[NU * LANES], cmd[NU * LANES], tau[NU * LANES];
    double unused[NU * LANES], x_ref[NX * LANES], a_ref[NQ * LANES];
    lane_book b;
    long k, recorded = 0;
    int i, j;
#ifdef SIM_COMPUTED_TORQUE
    block_constants c;
    ref_lanes r0;
    const int referenced = open_loop && (in->ref != NULL || in->table != NULL);
#endif

#ifdef SIM_ENERGY_SWINGUP
    const int refused = fb == NULL && !open_loop;
#else
    const int refused = (fb == NULL && !open_loop) || (fb != NULL && fb->energy);
#endif

    if (count < 1 || count > LANES) return 0;
    if (refused) { /* no controller here (or no energy law): the runtime never asks for it */
        for (j = 0; j < count * SUMMARY_SIZE; ++j) summaries[j] = NAN;
        for (j = 0; j < count; ++j) summaries[(long)j * SUMMARY_SIZE + NX + 3] = 1.0;
        return count;
    }
#ifdef SIM_COMPUTED_TORQUE
    c.sinusoid = in->ref != NULL;
#endif
    g.saturate = in->tau_max != NULL;
    g.scaled = ds != NULL && ds->torque_factor != NULL;
    g.first_order = g.scaled && ds->first_order;
    g.any_noisy = g.any_torque_noisy = g.any_delay = 0;
    for (j = 0; j < LANES; ++j) {
        /* padding lanes repeat the block's last trajectory; their results are dropped */
        const long t = first + (j < count ? j : count - 1);
        const double *pp = in->p_plant + t * in->p_plant_stride;
        const double *x0 = in->x0 + t * in->x0_stride;
        const double *limit = in->tau_max != NULL ? in->tau_max + t * in->tau_max_stride : NULL;
        const double *std = in->noise_std != NULL ? in->noise_std + t * in->noise_std_stride : NULL;
        double values[PLANT_CONSTS + REF_CONSTS];
        SIM_MODEL(xdot_prepare)(pp, values);
        scatter(plant, values, PLANT_CONSTS, j);
#ifdef SIM_COMPUTED_TORQUE
        if (c.sinusoid) {
            SIM_MODEL(reference_sinusoid_prepare)(in->ref + t * in->ref_stride, values);
            scatter(c.ref, values, REF_CONSTS, j);
        }
#endif
        g.p[j] = pp;
        for (i = 0; i < NX; ++i) x[i * LANES + j] = x0[i];
        g.noisy[j] = 0;
        for (i = 0; i < NU; ++i) g.tau_max[i * LANES + j] = limit != NULL ? limit[i] : INFINITY;
        for (i = 0; i < NX; ++i) {
            g.std[i * LANES + j] = std != NULL ? std[i] : 0.0;
            if (g.std[i * LANES + j] != 0.0) g.noisy[j] = 1;
        }
        g.key[j] = noise_key(in->seed, in->trajectory_offset + t);
        g.torque_key[j] = torque_key(g.key[j]);
        g.torque_noisy[j] = 0;
        g.delay[j] = 0;
        g.pulses[j] = NULL;
        for (i = 0; i < NU; ++i) {
            g.torque_std[i * LANES + j] = 0.0;
            g.factor[i * LANES + j] = 1.0;
        }
        if (ds != NULL) {
            if (ds->torque_noise_std != NULL) {
                const double *row = ds->torque_noise_std + t * ds->torque_noise_std_stride;
                for (i = 0; i < NU; ++i) {
                    g.torque_std[i * LANES + j] = row[i];
                    if (row[i] != 0.0) g.torque_noisy[j] = 1;
                }
            }
            if (ds->torque_factor != NULL) {
                const double *row = ds->torque_factor + t * ds->torque_factor_stride;
                for (i = 0; i < NU; ++i) g.factor[i * LANES + j] = row[i];
            }
            if (ds->delay != NULL && ring) {
                const long d = ds->delay[t * ds->delay_stride];
                /* the caller sizes the ring for its largest delay */
                g.delay[j] = d < 0 ? 0 : (d > ds->max_delay ? ds->max_delay : d);
            }
            if (ds->pulses != NULL && ds->n_pulses > 0) g.pulses[j] = ds->pulses + t * ds->pulses_stride;
        }
        g.any_noisy |= g.noisy[j];
        g.any_torque_noisy |= g.torque_noisy[j];
        g.any_delay |= g.delay[j] > 0;
        if (fb != NULL) {
            f.lqr[j] = fb->lqr != NULL ? fb->lqr + t * fb->lqr_stride : NULL;
            f.table[j] = fb->table != NULL ? fb->table + t * fb->table_stride : NULL;
            f.S[j] = fb->S != NULL ? fb->S + t * fb->S_stride : NULL;
            f.energy_p[j] = fb->energy ? fb->energy_p + t * fb->energy_p_stride : NULL;
            f.goal[j] = 0.0;
#ifdef SIM_ENERGY_SWINGUP
            if (f.energy_p[j] != NULL) SIM_MODEL(goal_energy)(f.energy_p[j], &f.goal[j]);
#endif
            /* the table from the start; without one the energy law, or the LQR */
            f.mode[j] = f.table[j] != NULL ? 0 : (fb->energy ? 2 : 1);
            f.cursor[j] = 0;
        }
    }
    book_open(&b, count);
    for (i = 0; i < NX * LANES; ++i) noise[i] = 0.0;
    for (i = 0; i < NU * LANES; ++i) z[i] = cmd[i] = g.last[i] = 0.0;
    for (i = 0; i < NX * LANES; ++i) x_ref[i] = 0.0;
    for (i = 0; i < NQ * LANES; ++i) a_ref[i] = 0.0;

    for (k = 0; k <= n; ++k) {
        const double weight = k == 0 || k == n ? 0.5 : 1.0;
        /* the stage times, as reference_at computes them */
        const double t0 = 0.5 * (double)(2 * k) * h, th = 0.5 * (double)(2 * k + 1) * h;
        const double t1 = 0.5 * (double)(2 * k + 2) * h;
        const int update = !open_loop && (continuous || k % hold == 0);
        if (k % SIM_POLL_STEPS == 0 && k > 0) {
            if (cancelled(ctl)) return -1;
            report(ctl, done_before + (long long)count * k);
        }
        /* 1. the measurement noise of step k, and the ring of delayed measurements */
        if (!open_loop && g.any_noisy && (update || g.any_delay)) general_draw(&g, k, noise);
        if (g.any_delay) {
            for (j = 0; j < LANES; ++j) {
                double *slot = history + ((long)j * ring + k % ring) * NX;
                const long from = k - g.delay[j] > 0 ? k - g.delay[j] : 0;
                const double *seen = history + ((long)j * ring + from % ring) * NX;
                if (!g.delay[j]) continue;
                for (i = 0; i < NX; ++i) slot[i] = g.noisy[j] ? x[i * LANES + j] + noise[i * LANES + j] : x[i * LANES + j];
                for (i = 0; i < NX; ++i) y[i * LANES + j] = seen[i];
            }
        }
        /* 2. the control update: the law chosen and, sampled, evaluated and held */
        if (update) {
            general_measure(&g, x, noise, y);
            for (j = 0; j < LANES; ++j) {
                double yj[NX], uj[NU];
                for (i = 0; i < NX; ++i) yj[i] = y[i * LANES + j];
                choose_law(fb, &f, j, t0, yj);
                if (continuous) continue;
                lane_torque(fb, &f, j, t0, yj, uj);
                for (i = 0; i < NU; ++i) cmd[i * LANES + j] = uj[i];
            }
        } else if (open_loop) {
            for (j = 0; j < LANES; ++j) {
                const long t = first + (j < count ? j : count - 1);
                const double *row = in->torque + t * in->torque_stride + (long)NU * k;
                for (i = 0; i < NU; ++i) cmd[i * LANES + j] = row[i];
            }
        }
        /* 3. the torque noise of step k, held over the step */
        if (g.any_torque_noisy) general_torque_draw(&g, k, z);
        /* the reference of step k: the acting law's, or the open loop's */
        if (fb != NULL) {
            for (j = 0; j < LANES; ++j) {
                double law[LQR_ROW];
                law_at(fb, &f, j, t0, law);
                for (i = 0; i < NX; ++i) x_ref[i * LANES + j] = law[i];
            }
        }
#ifdef SIM_COMPUTED_TORQUE
        else if (referenced) {
            reference_at(in, &c, 2 * k, h, &r0);
            for (i = 0; i < NX * LANES; ++i) x_ref[i] = r0.x[i];
            for (i = 0; i < NQ * LANES; ++i) a_ref[i] = r0.a[i];
        }
#endif
        /* 4. the first stage, whose torque is recorded */
        general_stage(fb, &f, &g, ds, continuous, plant, x, noise, y, t0, t0, cmd, z, k1, tau);

        book_step(&b, cfg, k, weight, x, x_ref, tau);
        book_record(&b, cfg, k, samples, records, &recorded, x, tau, x_ref, a_ref);
        if (k == n || b.live == 0) break;

        axpy(xs, x, 0.5 * h, k1);
        general_stage(fb, &f, &g, ds, continuous, plant, xs, noise, y, th, t0, cmd, z, k2, unused);
        axpy(xs, x, 0.5 * h, k2);
        general_stage(fb, &f, &g, ds, continuous, plant, xs, noise, y, th, t0, cmd, z, k3, unused);
        axpy(xs, x, h, k3);
        general_stage(fb, &f, &g, ds, continuous, plant, xs, noise, y, t1, t0, cmd, z, k4, unused);
        /* the motor's response state: the step's applied torque (the same at every stage when held) */
        if (g.first_order) for (i = 0; i < NU * LANES; ++i) g.last[i] = tau[i];
        for (j = 0; j < NX * LANES; ++j) x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        if (book_retire(&b, x, k, h, cfg->bound) == 0) break;
        book_park(&b, x);
    }
    return book_summarise(&b, x, n, summaries);
}
