/* robot_dynamics.c: the dynamics of the DiamondRobot model in C99 (plant_fmu.runtime: kinematics,
 * dynamics.dynamics_coefficients, dynamics.make_terms_evaluator, robot.Plant._make_model,
 * integrator.rk4_second_order) in Python's order of operations, every operation that raises in
 * Python checked where Python would raise. The data sheet is robot_data.h (generated). */
#define ROBOT_MODEL_DATA   /* robot_data.h: also the data sheet */
/* no FMA contraction, whatever the flags (before the includes: the headers' inline code too) */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#elif defined(_MSC_VER)
#pragma fp_contract(off)
#endif
#include "robot_internal.h"

/* No fused multiply-add, whatever the host's flags (GNU C modes contract a*b+c by default where the
 * CPU has FMA, e.g. aarch64 or -march=native): Python rounds every operation, and one rounding
 * difference in the substep rule's rate can change the number of RK4 substeps. */

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------------------------------------
 * libm calls on constants, made through volatile pointers so that no compiler folds them at
 * compile time (its folding may round differently from the libm the Python flavour calls). */

double libm_sin(double x)
{
    double (*volatile f)(double) = sin;
    return f(x);
}

double libm_cos(double x)
{
    double (*volatile f)(double) = cos;
    return f(x);
}

double libm_pow(double x, double y)
{
    double (*volatile f)(double, double) = pow;
    return f(x, y);
}

/* ------------------------------------------------------------------------------------------------
 * Kinematics (plant_fmu.kinematics). */

/* check_workspace(phi, gamma, alpha, beta, margin): 1 (and the message) if the pose violates it. */
int workspace_violated(const RobotModel *m, double phi, double gamma, double margin, RobotText *t)
{
    double lower = gamma - m->low;
    double upper = m->high - gamma;
    double distance;
    if (lower > margin && upper > margin) {
        return 0;
    }
    if (t == NULL) {
        return 1;
    }
    if (!isfinite(gamma)) {
        text_add(t, "pose phi = ");
        text_repr(t, phi);
        text_add(t, " rad, gamma = ");
        text_repr(t, gamma);
        text_add(t, " rad is not finite (singularity margin ");
        text_g(t, margin, 6);
        text_add(t, " rad)");
        return 1;
    }
    text_add(t, "pose phi = ");
    text_g(t, phi, 6);
    text_add(t, " rad, gamma = ");
    text_g(t, gamma, 6);
    text_add(t, " rad (");
    text_g(t, gamma * ROBOT_RAD_TO_DEG, 4);
    text_add(t, " deg) is ");
    distance = lower <= upper ? lower : upper;
    text_g(t, distance, 6);
    text_add(t, " rad from the singularity ");
    if (lower <= upper) {
        if (m->low == 0.0) {
            text_add(t, "gamma -> 0 (tool axis on the base axis)");
        } else {
            text_add(t, "gamma -> |alpha - beta| = ");
            text_g(t, m->low, 6);
            text_add(t, " rad");
        }
    } else {
        text_add(t, "gamma -> alpha + beta = ");
        text_g(t, m->high, 6);
        text_add(t, " rad (proximal and distal links in line)");
    }
    text_add(t, "; the singularity margin is ");
    text_g(t, margin, 6);
    text_add(t, " rad");
    return 1;
}

/* ------------------------------------------------------------------------------------------------
 * Dynamics (plant_fmu.dynamics): coefficients and the hot path of make_terms_evaluator. */

/* dynamics_coefficients(datasheet, factors, gravity_on); factors[link] = (mass, com, inertia). */
void robot_coefficients(const RobotModel *m, const double factors[ROBOT_N_LINKS][3], int gravity_on,
                               RobotCoefficients *k)
{
    double sa = m->sa, ca = m->ca, sb = m->sb, cb = m->cb;
    double inertia[ROBOT_N_LINKS][4], moment[ROBOT_N_LINKS][2];
    double q1[3], q2[3], k_b, k_c, k_d, ms, mc;
    double jz_p1, jz_p2, jzz1, jxz1, jzz2, jxz2;
    int i;
    for (i = 0; i < ROBOT_N_LINKS; i++) {
        const RobotLinkData *link = &robot_links[i];
        double mass = link->mass * factors[i][0];
        double com_distance = link->com_distance * factors[i][1];
        double ixx = link->inertia_com[0] * factors[i][2];
        double iyy = link->inertia_com[1] * factors[i][2];
        double izz = link->inertia_com[2] * factors[i][2];
        double s = libm_sin(link->com_arc), c = libm_cos(link->com_arc);
        double ml2 = mass * libm_pow(com_distance, 2.0);
        inertia[i][0] = ixx + ml2 * c * c;
        inertia[i][1] = iyy + ml2;
        inertia[i][2] = izz + ml2 * s * s;
        inertia[i][3] = -ml2 * s * c;
        moment[i][0] = mass * com_distance * s;
        moment[i][1] = mass * com_distance * c;
    }
    jz_p1 = inertia[ROBOT_LINK_PROXIMAL_1][2];
    jz_p2 = inertia[ROBOT_LINK_PROXIMAL_2][2];
    {
        const double *j1 = inertia[ROBOT_LINK_DISTAL_1], *j2 = inertia[ROBOT_LINK_DISTAL_2];
        q1[0] = j1[1] * sa * sa + j1[2] * ca * ca;
        q1[1] = 2.0 * j1[3] * sa * ca;
        q1[2] = (j1[0] - j1[1]) * sa * sa;
        q2[0] = j2[1] * sa * sa + j2[2] * ca * ca;
        q2[1] = 2.0 * j2[3] * sa * ca;
        q2[2] = (j2[0] - j2[1]) * sa * sa;
        jzz1 = j1[2];
        jxz1 = j1[3];
        jzz2 = j2[2];
        jxz2 = j2[3];
    }
    k_b = k_c = k_d = 0.0;  /* k_a only enters the constant part of V */
    ms = moment[ROBOT_LINK_PROXIMAL_1][0];
    mc = moment[ROBOT_LINK_PROXIMAL_1][1];
    k_c += ms / sa;
    ms = moment[ROBOT_LINK_PROXIMAL_2][0];
    mc = moment[ROBOT_LINK_PROXIMAL_2][1];
    k_b += ms / sa;
    ms = moment[ROBOT_LINK_DISTAL_1][0];
    mc = moment[ROBOT_LINK_DISTAL_1][1];
    k_d += ms / sb;
    k_c += mc - ms * cb / sb;
    ms = moment[ROBOT_LINK_DISTAL_2][0];
    mc = moment[ROBOT_LINK_DISTAL_2][1];
    k_d += ms / sb;
    k_b += mc - ms * cb / sb;
    k->m0 = jz_p1 + jz_p2 + q1[0] + q2[0];
    k->m1 = q1[1] + q2[1];
    k->m2 = q1[2] + q2[2];
    k->n0 = jz_p1 - jz_p2 + q1[0] - q2[0];
    k->n1 = q1[1] - q2[1];
    k->n2 = q1[2] - q2[2];
    k->e0 = ca * (jzz1 + jzz2);
    k->e1 = sa * (jxz1 + jxz2);
    k->f0 = ca * (jzz1 - jzz2);
    k->f1 = sa * (jxz1 - jxz2);
    k->hz = jzz1 + jzz2;
    k->kb = gravity_on ? k_b * sa : 0.0;
    k->kc = gravity_on ? k_c * sa : 0.0;
    k->kd = gravity_on ? k_d : 0.0;
    k->two_m2 = 2.0 * k->m2;
    k->two_n2 = 2.0 * k->n2;
    k->two_e1 = 2.0 * k->e1;
    k->two_hz = 2.0 * k->hz;
}

#define FAIL(what) do { fail->kind = (what); return 1; } while (0)
#define CHECK_DIVISOR(d) do { if ((d) == 0.0) FAIL(ROBOT_FAIL_ZERO_DIVISION); } while (0)
#define CHECK_SQRT(x) do { if ((x) < 0.0) FAIL(ROBOT_FAIL_DOMAIN); } while (0)
#define CHECK_TRIG(x) do { if (isinf(x)) FAIL(ROBOT_FAIL_DOMAIN); } while (0)

/* Products of the geometry shared by both parameter sets. */
typedef struct RobotShared {
    double w, dw, a1, a2, c1, c2, a1a1, a1c1, c1c1, a1a2, mixed, a1c1dw, c1c2, a1dw, c1dw;
    double gc1, gb2, gd_phi, gd_gamma, pd2, gd2, pdgd;
} RobotShared;

static void parameter_set_terms(const RobotCoefficients *k, const RobotShared *s, double *m11_out,
                                double *m12_out, double *m22_out, double *h1_out, double *h2_out)
{
    double w = s->w;
    double m11 = k->m0 + w * (k->m1 + k->m2 * w);
    double p = k->n0 + w * (k->n1 + k->n2 * w);
    double fr = k->f0 + k->f1 * w;
    double e = k->e0 + k->e1 * w;
    double d11 = s->dw * (k->m1 + k->two_m2 * w);
    double d12 = s->a2 * p + s->a1dw * (k->n1 + k->two_n2 * w) + s->c2 * fr + s->c1dw * k->f1;
    double d22 = s->a1a2 * m11 + s->a1a1 * d11 + s->mixed * e + k->two_e1 * s->a1c1dw + k->two_hz * s->c1c2;
    *m11_out = m11;
    *m12_out = s->a1 * p + s->c1 * fr;
    *m22_out = s->a1a1 * m11 + 2.0 * s->a1c1 * e + s->c1c1 * k->hz;
    *h1_out = d11 * s->pdgd + d12 * s->gd2 - (k->kc * s->gc1 + k->kb * s->gb2 + k->kd * s->gd_phi);
    *h2_out = 0.5 * (d22 * s->gd2 - d11 * s->pd2) - (s->a1 * (k->kc * s->gc1 - k->kb * s->gb2) + k->kd * s->gd_gamma);
}

/* make_terms_evaluator(robot, nominal)(phi, gamma, phi_dot, gamma_dot); 1 on failure. */
int robot_terms(const RobotModel *m, double phi, double gamma, double phi_dot, double gamma_dot,
                       RobotTerms *out, RobotFailure *fail)
{
    RobotShared s;
    double cg, sg, half, half2, sa_sg, cos_a, sin_a, dcos, ddcos, one_minus_w, sin_c, sp, cp;
    double x, st1, ct1, st2, ct2;
    if (!(m->low < gamma && gamma < m->high)) {
        fail->phi = phi;
        fail->gamma = gamma;
        FAIL(ROBOT_FAIL_WORKSPACE);
    }
    cg = cos(gamma);
    sg = sin(gamma);
    half = sin(0.5 * gamma);
    half2 = half * half;
    sa_sg = m->sa * sg;
    CHECK_DIVISOR(sa_sg);
    cos_a = (m->cb_ca + 2.0 * m->ca * half2) / sa_sg;
    x = 1.0 - cos_a * cos_a;
    CHECK_SQRT(x);
    sin_a = sqrt(x);
    x = sa_sg * sg;
    CHECK_DIVISOR(x);
    dcos = (m->ca_cb + 2.0 * m->cb * half2) / x;
    x = sa_sg * sg * sg;
    CHECK_DIVISOR(x);
    ddcos = (4.0 * m->cb * half2 * half2 - 2.0 * cg * m->ca_cb) / x;
    CHECK_DIVISOR(sin_a);
    s.a1 = -dcos / sin_a;
    s.a2 = (-ddcos - cos_a * s.a1 * s.a1) / sin_a;
    CHECK_DIVISOR(m->sasb);
    one_minus_w = (2.0 * half2 - m->k_low) / m->sasb;
    s.w = 1.0 - one_minus_w;
    x = one_minus_w * (2.0 - one_minus_w);
    CHECK_SQRT(x);
    sin_c = sqrt(x);
    s.dw = -sg / m->sasb;
    CHECK_DIVISOR(sin_c);
    s.c1 = -s.dw / sin_c;
    x = m->sasb * sin_c * sin_c;
    CHECK_DIVISOR(x);
    s.c2 = (cg * sin_c + sg * s.w * s.dw / sin_c) / x;
    CHECK_TRIG(phi);
    sp = sin(phi);
    cp = cos(phi);
    s.a1a1 = s.a1 * s.a1;
    s.a1c1 = s.a1 * s.c1;
    s.c1c1 = s.c1 * s.c1;
    s.a1a2 = 2.0 * s.a1 * s.a2;
    s.mixed = 2.0 * (s.a2 * s.c1 + s.a1 * s.c2);
    s.a1c1dw = s.a1c1 * s.dw;
    s.c1c2 = s.c1 * s.c2;
    s.a1dw = s.a1 * s.dw;
    s.c1dw = s.c1 * s.dw;
    st1 = sp * cos_a + cp * sin_a;
    ct1 = cp * cos_a - sp * sin_a;
    st2 = sp * cos_a - cp * sin_a;
    ct2 = cp * cos_a + sp * sin_a;
    s.gc1 = m->gy * ct1 - m->gx * st1;
    s.gb2 = m->gy * ct2 - m->gx * st2;
    s.gd_phi = sg * (m->gy * cp - m->gx * sp);
    s.gd_gamma = cg * (m->gx * cp + m->gy * sp) - m->gz * sg;
    s.pd2 = phi_dot * phi_dot;
    s.gd2 = gamma_dot * gamma_dot;
    s.pdgd = phi_dot * gamma_dot;
    parameter_set_terms(&m->robot, &s, &out->m11, &out->m12, &out->m22, &out->h1, &out->h2);
    out->a1 = s.a1;
    parameter_set_terms(&m->model, &s, &out->n11, &out->n12, &out->n22, &out->nh1, &out->nh2);
    return 0;
}

/* ------------------------------------------------------------------------------------------------
 * The plant (plant_fmu.robot.Plant._make_model, integrator.rk4_second_order, Plant.do_step). */

/* The applied torques (IDC + PD or the commanded ones, then the limits); 1 on failure. */
int robot_torques(const RobotModel *m, const RobotTerms *t, double phi, double gamma, double phi_dot,
                         double gamma_dot, double *t1_out, double *t2_out, RobotFailure *fail)
{
    double t1, t2;
    if (m->setpoint) {  /* tau = J^-T (M^ (Kp (X* - X) - Kd Xdot) + h^) */
        double acc1 = m->kp1 * (m->held[0] - phi) - m->kd1 * phi_dot;
        double acc2 = m->kp2 * (m->held[1] - gamma) - m->kd2 * gamma_dot;
        double force = t->n11 * acc1 + t->n12 * acc2 + t->nh1;
        double numerator = t->n12 * acc1 + t->n22 * acc2 + t->nh2;
        double ratio;
        CHECK_DIVISOR(t->a1);
        ratio = numerator / t->a1;
        t1 = 0.5 * (force + ratio);
        t2 = 0.5 * (force - ratio);
    } else {
        t1 = m->held[2];
        t2 = m->held[3];
    }
    if (m->limit1) {
        t1 = t1 > m->tmax1 ? m->tmax1 : (t1 < -m->tmax1 ? -m->tmax1 : t1);
    }
    if (m->limit2) {
        t2 = t2 > m->tmax2 ? m->tmax2 : (t2 < -m->tmax2 ? -m->tmax2 : t2);
    }
    *t1_out = t1;
    *t2_out = t2;
    return 0;
}

/* 1 if robot_outputs kept the terms at exactly (bit for bit) this state. */
int robot_kept_at(const RobotModel *m, double phi, double gamma, double phi_dot, double gamma_dot)
{
    const double state[4] = {phi, gamma, phi_dot, gamma_dot};
    return m->kept && memcmp(state, m->kept_at, sizeof state) == 0;
}

/* Xddot(X, Xdot) with the held inputs; 1 on failure. */
int robot_acceleration(const RobotModel *m, double phi, double gamma, double phi_dot, double gamma_dot,
                              double *acc1, double *acc2, RobotFailure *fail)
{
    RobotTerms t;
    double t1, t2, q1, q2, det;
    if (robot_kept_at(m, phi, gamma, phi_dot, gamma_dot)) {
        t = m->kept_terms;   /* what robot_terms returns there (a pure function of the state) */
    } else if (robot_terms(m, phi, gamma, phi_dot, gamma_dot, &t, fail)) {
        return 1;
    }
    if (robot_torques(m, &t, phi, gamma, phi_dot, gamma_dot, &t1, &t2, fail)) {
        return 1;
    }
    if (m->friction) {
        double rate1 = phi_dot + t.a1 * gamma_dot;
        double rate2 = phi_dot - t.a1 * gamma_dot;
        t1 -= m->b1 * rate1 + (rate1 > 0.0 ? m->f1 : (rate1 < 0.0 ? -m->f1 : 0.0));
        t2 -= m->b2 * rate2 + (rate2 > 0.0 ? m->f2 : (rate2 < 0.0 ? -m->f2 : 0.0));
    }
    q1 = t1 + t2 - t.h1;
    q2 = t.a1 * (t1 - t2) - t.h2;
    det = t.m11 * t.m22 - t.m12 * t.m12;
    CHECK_DIVISOR(det);
    *acc1 = (t.m22 * q1 - t.m12 * q2) / det;
    *acc2 = (t.m11 * q2 - t.m12 * q1) / det;
    return 0;
}

/* One RK4 step of dt for q'' = a(q, q'), in place; 1 on failure (the state then is undefined). */
int robot_rk4(const RobotModel *m, double *state, double dt, RobotFailure *fail)
{
    double q1 = state[0], q2 = state[1], v1 = state[2], v2 = state[3];
    double half = 0.5 * dt;
    double a11, a12, a21, a22, a31, a32, a41, a42, p1, p2, r1, r2, s1, s2, sixth;
    if (robot_acceleration(m, q1, q2, v1, v2, &a11, &a12, fail)) {
        return 1;
    }
    p1 = v1 + half * a11;
    p2 = v2 + half * a12;
    if (robot_acceleration(m, q1 + half * v1, q2 + half * v2, p1, p2, &a21, &a22, fail)) {
        return 1;
    }
    r1 = v1 + half * a21;
    r2 = v2 + half * a22;
    if (robot_acceleration(m, q1 + half * p1, q2 + half * p2, r1, r2, &a31, &a32, fail)) {
        return 1;
    }
    s1 = v1 + dt * a31;
    s2 = v2 + dt * a32;
    if (robot_acceleration(m, q1 + dt * r1, q2 + dt * r2, s1, s2, &a41, &a42, fail)) {
        return 1;
    }
    sixth = dt / 6.0;
    state[0] = q1 + sixth * (v1 + 2.0 * p1 + 2.0 * r1 + s1);
    state[1] = q2 + sixth * (v2 + 2.0 * p2 + 2.0 * r2 + s2);
    state[2] = v1 + sixth * (a11 + 2.0 * a21 + 2.0 * a31 + a41);
    state[3] = v2 + sixth * (a12 + 2.0 * a22 + 2.0 * a32 + a42);
    return 0;
}
