/*
 * Hand-written baseline: fixed-step RK4 of the closed loop
 *   plant:      theta' = omega
 *               omega' = -(g/L) sin(theta) - b/(m L^2) omega + tau/(m L^2)
 *   reference:  theta_d = A cos(w t + phi) + offset (and its two derivatives)
 *   controller: v   = ddtheta_d + K1 e + K2 de,  e = theta_d - theta, de = dtheta_d - omega
 *               tau = m_c g_c L_c sin(theta) + b_c omega + m_c L_c^2 v
 *
 * This is the code a careful person writes by hand in plain C99: derived
 * constants are hoisted out of the loops and sin(theta) is computed once per
 * RK4 stage (the plant and the controller both need it), nothing else.
 * The controller is evaluated at every RK4 stage, so the reference is
 * evaluated at t, t + dt/2 (twice) and t + dt.
 *
 * Build: cc -O2 -std=c99 -fPIC -shared hand_c.c -o hand_c.so -lm
 */
#include <math.h>

/* Layout mirrored by the ctypes.Structure HandCParams in baselines.py. */
typedef struct {
    double m, L, g, b;         /* plant */
    double m_c, L_c, g_c, b_c; /* the controller's model of the plant */
    double K1, K2;             /* LQ gains */
    double A, w, phi, offset;  /* reference */
} hand_c_params;

/* Constants derived once per call, so the inner loop only multiplies. */
typedef struct {
    double g_over_L, b_over_mL2, inv_mL2; /* plant */
    double mgL_c, b_c, mL2_c;             /* controller */
    double K1, K2;
    double A, w, phi, offset, Aw, Aw2;    /* reference */
} derived;

static derived derive(const hand_c_params *p)
{
    derived d;
    double mL2 = p->m * p->L * p->L;
    d.g_over_L = p->g / p->L;
    d.b_over_mL2 = p->b / mL2;
    d.inv_mL2 = 1.0 / mL2;
    d.mgL_c = p->m_c * p->g_c * p->L_c;
    d.b_c = p->b_c;
    d.mL2_c = p->m_c * p->L_c * p->L_c;
    d.K1 = p->K1;
    d.K2 = p->K2;
    d.A = p->A;
    d.w = p->w;
    d.phi = p->phi;
    d.offset = p->offset;
    d.Aw = p->A * p->w;
    d.Aw2 = p->A * p->w * p->w;
    return d;
}

/* Closed-loop right-hand side at time t; writes (theta', omega'). */
static void closed_loop(const derived *d, double t, double th, double om,
                        double *dth, double *dom)
{
    double s = sin(th); /* shared by the plant and the controller */
    double arg = d->w * t + d->phi;
    double c_ref = cos(arg);
    double th_d = d->A * c_ref + d->offset;
    double dth_d = -d->Aw * sin(arg);
    double ddth_d = -d->Aw2 * c_ref;
    double v = ddth_d + d->K1 * (th_d - th) + d->K2 * (dth_d - om);
    double tau = d->mgL_c * s + d->b_c * om + d->mL2_c * v;
    *dth = om;
    *dom = -d->g_over_L * s - d->b_over_mL2 * om + tau * d->inv_mL2;
}

/*
 * Integrate n_traj trajectories for n_steps steps of size dt from t = 0.
 * x0 and x_final are row-major (n_traj, 2) arrays of (theta, omega).
 * Time is k*dt rather than an accumulated sum, to match the other engines.
 */
void hand_c_run(long n_traj, const double *x0, double dt, long n_steps,
                const hand_c_params *p, double *x_final)
{
    derived d = derive(p);
    double half = 0.5 * dt, sixth = dt / 6.0;
    for (long i = 0; i < n_traj; ++i) {
        double th = x0[2 * i], om = x0[2 * i + 1];
        for (long k = 0; k < n_steps; ++k) {
            double t = (double)k * dt;
            double k1t, k1o, k2t, k2o, k3t, k3o, k4t, k4o;
            closed_loop(&d, t, th, om, &k1t, &k1o);
            closed_loop(&d, t + half, th + half * k1t, om + half * k1o, &k2t, &k2o);
            closed_loop(&d, t + half, th + half * k2t, om + half * k2o, &k3t, &k3o);
            closed_loop(&d, t + dt, th + dt * k3t, om + dt * k3o, &k4t, &k4o);
            th += sixth * (k1t + 2.0 * k2t + 2.0 * k3t + k4t);
            om += sixth * (k1o + 2.0 * k2o + 2.0 * k3o + k4o);
        }
        x_final[2 * i] = th;
        x_final[2 * i + 1] = om;
    }
}
