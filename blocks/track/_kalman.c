/* track/kalman.py's two-model (IMM) Kalman bank in C: a frame's prediction (KalmanBank._imm_predict), the
 * assignment likelihood (KalmanBank.log_likelihood) and the PDA correction (KalmanBank._imm_update), each the
 * numpy code's operations in its order.  Not the numpy path's bits: numpy's small matrix products go to BLAS,
 * whose kernels sum in their own order (with fused multiply-adds), and its logarithms, exponentials and arc
 * cosines are its own vector code; the C library's differ from them in the last bit or two.  The tests compare
 * the two paths to 1e-9 and the tracks they give.  Every result depends only on the filters' states, never on
 * the batch a frame came in.
 *
 * Layout (C order, float64): x (n, 6), P (n, 6, 6), xm (2, n, 6), Pm (2, n, 6, 6), mu (n, 2); F2, Q2 (2, 6, 6);
 * Pi (2, 2); obs (q, 3) unit vectors.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define LOG_2PI 1.8378770664093453

/* position back on the unit sphere, velocity tangent to it (KalmanBank._project) */
static void project(double *x)
{
    double nrm = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    x[0] /= nrm;
    x[1] /= nrm;
    x[2] /= nrm;
    double dv = x[3] * x[0] + x[4] * x[1] + x[5] * x[2];
    x[3] -= dv * x[0];
    x[4] -= dv * x[1];
    x[5] -= dv * x[2];
}

/* the track estimate: probability-weighted mean of the models (KalmanBank._combine) */
static void combine(int64_t n, const double *xm, const double *Pm, const double *mu, double *x, double *P)
{
    for (int64_t t = 0; t < n; t++) {
        const double *m0 = xm + 6 * t, *m1 = xm + 6 * (n + t);
        const double w0 = mu[2 * t], w1 = mu[2 * t + 1];
        double *xt = x + 6 * t, *pt = P + 36 * t;
        double d0[6], d1[6];
        for (int k = 0; k < 6; k++) {
            xt[k] = w0 * m0[k] + w1 * m1[k];
            d0[k] = m0[k] - xt[k];
            d1[k] = m1[k] - xt[k];
        }
        const double *p0 = Pm + 36 * t, *p1 = Pm + 36 * (n + t);
        for (int a = 0; a < 6; a++)
            for (int b = 0; b < 6; b++)
                pt[6 * a + b] = (w0 * p0[6 * a + b] + w1 * p1[6 * a + b]) + (w0 * d0[a] * d0[b] + w1 * d1[a] * d1[b]);
        project(xt);
    }
}

/* c = mu Pi; the models' states mixed (and put back on the sphere), each predicted with its own motion model
 * (and put back on the sphere); then combined. */
int flowears_kalman_imm_predict(int64_t n, double *xm, double *Pm, double *mu, const double *F2, const double *Q2,
                                const double *Pi, double *x, double *P)
{
    for (int64_t t = 0; t < n; t++) {
        const double mu0 = mu[2 * t], mu1 = mu[2 * t + 1];
        double c[2], w[2][2];
        for (int j = 0; j < 2; j++) c[j] = mu0 * Pi[j] + mu1 * Pi[2 + j];
        for (int i = 0; i < 2; i++)
            for (int j = 0; j < 2; j++) w[i][j] = (i ? mu1 : mu0) * Pi[2 * i + j] / fmax(c[j], 1e-300);
        double x0[2][6], p0[2][36];
        const double *xi[2] = {xm + 6 * t, xm + 6 * (n + t)}, *pi[2] = {Pm + 36 * t, Pm + 36 * (n + t)};
        for (int j = 0; j < 2; j++) {
            for (int k = 0; k < 6; k++) x0[j][k] = w[0][j] * xi[0][k] + w[1][j] * xi[1][k];
            project(x0[j]);
            double d[2][6];
            for (int i = 0; i < 2; i++)
                for (int k = 0; k < 6; k++) d[i][k] = xi[i][k] - x0[j][k];
            for (int a = 0; a < 6; a++)
                for (int b = 0; b < 6; b++)
                    p0[j][6 * a + b] = (w[0][j] * pi[0][6 * a + b] + w[1][j] * pi[1][6 * a + b])
                                       + (w[0][j] * d[0][a] * d[0][b] + w[1][j] * d[1][a] * d[1][b]);
        }
        for (int j = 0; j < 2; j++) {
            const double *f = F2 + 36 * j, *q = Q2 + 36 * j;
            double *xo = xm + 6 * (j * n + t), *po = Pm + 36 * (j * n + t);
            double fp[36];
            for (int a = 0; a < 6; a++) {
                double s = 0.0;
                for (int b = 0; b < 6; b++) s += f[6 * a + b] * x0[j][b];
                xo[a] = s;
            }
            for (int a = 0; a < 6; a++)
                for (int b = 0; b < 6; b++) {
                    double s = 0.0;
                    for (int e = 0; e < 6; e++) s += f[6 * a + e] * p0[j][6 * e + b];
                    fp[6 * a + b] = s;
                }
            for (int a = 0; a < 6; a++)
                for (int b = 0; b < 6; b++) {
                    double s = 0.0;
                    for (int e = 0; e < 6; e++) s += fp[6 * a + e] * f[6 * b + e];
                    po[6 * a + b] = s + q[6 * a + b];
                }
            project(xo);
        }
        mu[2 * t] = c[0];
        mu[2 * t + 1] = c[1];
    }
    combine(n, xm, Pm, mu, x, P);
    return 0;
}

/* the tangent plane at u: e1 = ref x u (ref z, or x near the poles), normalised; e2 = u x e1 */
static void tangent_basis(const double *u, double e[2][3])
{
    double a, b, c;
    if (fabs(u[2]) >= 0.9) { a = 0.0; b = -u[2]; c = u[1]; }
    else { a = -u[1]; b = u[0]; c = 0.0; }
    double m = sqrt(a * a + b * b + c * c);
    a /= m; b /= m; c /= m;
    e[0][0] = a; e[0][1] = b; e[0][2] = c;
    e[1][0] = u[1] * c - u[2] * b;
    e[1][1] = u[2] * a - u[0] * c;
    e[1][2] = u[0] * b - u[1] * a;
}

/* s = basis (P[:3, :3] + r2 I) basis^T, 2 x 2 (s[0], s[1], s[3]) */
static void tangent_cov(double e[2][3], const double *p, int64_t stride, double r2, double s[4])
{
    double c[3][3];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) c[a][b] = p[stride * a + b] + (a == b ? r2 : 0.0);
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) {
            double acc = 0.0;
            for (int a = 0; a < 3; a++) {
                double ec = 0.0;
                for (int b = 0; b < 3; b++) ec += e[i][b] * c[b][a];
                acc += ec * e[j][a];
            }
            s[2 * i + j] = acc;
        }
}

/* out (n, q): log of observation_mass x the predicted Gaussian density per steradian (log_likelihood) */
int flowears_kalman_log_likelihood(int64_t n, int64_t q, const double *x, const double *P, double r2, double log_mass,
                                   const double *obs, double *out)
{
    for (int64_t t = 0; t < n; t++) {
        const double *u = x + 6 * t;
        double e[2][3], s[4];
        tangent_basis(u, e);
        tangent_cov(e, P + 36 * t, 6, r2, s);
        const double a = s[0], b = s[1], d = s[3];
        const double det = a * d - b * b, hl = 0.5 * log(det);
        for (int64_t j = 0; j < q; j++) {
            const double *o = obs + 3 * j;
            double cs = u[0] * o[0] + u[1] * o[1] + u[2] * o[2];
            cs = fmin(fmax(cs, -1.0), 1.0);
            const double th = acos(cs);
            const double x1 = e[0][0] * o[0] + e[0][1] * o[1] + e[0][2] * o[2];
            const double x2 = e[1][0] * o[0] + e[1][1] * o[1] + e[1][2] * o[2];
            const double nm = sqrt(x1 * x1 + x2 * x2);
            const double r = th / fmax(nm, 1e-300), u1 = x1 * r, u2 = x2 * r;
            const double maha = (d * u1 * u1 - 2.0 * b * u1 * u2 + a * u2 * u2) / det;
            out[q * t + j] = log_mass - 0.5 * maha - LOG_2PI - hl;
        }
    }
    return 0;
}

/* log density per steradian of each observation around the filter (u, p's position block): _log_density */
static void log_density_row(const double *u, const double *p, int64_t stride, double r2, const double *obs, int64_t q,
                            double *out)
{
    double e[2][3], s[4];
    tangent_basis(u, e);
    tangent_cov(e, p, stride, r2, s);
    const double a = s[0], b = s[1], d = s[3];
    const double det = a * d - b * b, half_log_det = 0.5 * log(det);
    for (int64_t j = 0; j < q; j++) {
        const double *o = obs + 3 * j;
        double cs = u[0] * o[0] + u[1] * o[1] + u[2] * o[2];
        cs = fmin(fmax(cs, -1.0), 1.0);
        const double th = acos(cs);
        const double x1 = e[0][0] * o[0] + e[0][1] * o[1] + e[0][2] * o[2];
        const double x2 = e[1][0] * o[0] + e[1][1] * o[1] + e[1][2] * o[2];
        const double nm = sqrt(x1 * x1 + x2 * x2);
        const double r = th / fmax(nm, 1e-300), e0 = x1 * r, e1 = x2 * r;
        const double maha = (d * (e0 * e0) - 2.0 * b * e0 * e1 + a * (e1 * e1)) / det;
        out[j] = -0.5 * maha - LOG_2PI - half_log_det;
    }
}

/* inverse of a symmetric positive 3 x 3 matrix (adjugate over determinant) */
static void inv3(const double m[3][3], double r[3][3])
{
    const double c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1], c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2],
                 c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    const double det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    r[0][0] = c00 / det;
    r[1][0] = c01 / det;
    r[2][0] = c02 / det;
    r[0][1] = (m[0][2] * m[2][1] - m[0][1] * m[2][2]) / det;
    r[1][1] = (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / det;
    r[2][1] = (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / det;
    r[0][2] = (m[0][1] * m[1][2] - m[0][2] * m[1][1]) / det;
    r[1][2] = (m[0][2] * m[1][0] - m[0][0] * m[1][2]) / det;
    r[2][2] = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det;
}

/* PDA correction of one filter (x, P) with the weights w (q,) and P_s = seen (KalmanBank._pda) */
static void pda(double *x, double *P, const double *obs, int64_t q, const double *w, double seen, double r2,
                double *innov)
{
    double s[3][3], si[3][3], k[6][3];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) s[a][b] = P[6 * a + b] + (a == b ? r2 : 0.0);
    inv3(s, si);
    for (int a = 0; a < 6; a++)
        for (int b = 0; b < 3; b++) {
            double acc = 0.0;
            for (int e = 0; e < 3; e++) acc += P[6 * a + e] * si[e][b];
            k[a][b] = acc;
        }
    double nu[3] = {0.0, 0.0, 0.0}, spread[3][3] = {{0.0}};
    for (int64_t j = 0; j < q; j++)
        for (int c = 0; c < 3; c++) innov[3 * j + c] = obs[3 * j + c] - x[c];
    for (int64_t j = 0; j < q; j++)
        for (int c = 0; c < 3; c++) nu[c] += w[j] * innov[3 * j + c];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            double acc = 0.0;
            for (int64_t j = 0; j < q; j++) acc += w[j] * innov[3 * j + a] * innov[3 * j + b];
            spread[a][b] = acc - nu[a] * nu[b];
        }
    for (int a = 0; a < 6; a++) {
        double acc = 0.0;
        for (int b = 0; b < 3; b++) acc += k[a][b] * nu[b];
        x[a] += acc;
    }
    /* P <- beta0 P + (1 - beta0) (P - K S K^T) + K spread K^T, symmetrised */
    double ks[6][3], ksp[6][3], pn[36];
    for (int a = 0; a < 6; a++)
        for (int b = 0; b < 3; b++) {
            double acc = 0.0, acc2 = 0.0;
            for (int e = 0; e < 3; e++) {
                acc += k[a][e] * s[e][b];
                acc2 += k[a][e] * spread[e][b];
            }
            ks[a][b] = acc;
            ksp[a][b] = acc2;
        }
    const double beta0 = 1.0 - seen, keep = 1.0 - beta0;
    for (int a = 0; a < 6; a++)
        for (int b = 0; b < 6; b++) {
            double kskt = 0.0, kspkt = 0.0;
            for (int e = 0; e < 3; e++) {
                kskt += ks[a][e] * k[b][e];
                kspkt += ksp[a][e] * k[b][e];
            }
            double pc = (P[6 * a + b] - kskt) * keep;
            pn[6 * a + b] = beta0 * P[6 * a + b] + pc + kspkt;
        }
    for (int a = 0; a < 6; a++)
        for (int b = 0; b < 6; b++) P[6 * a + b] = (pn[6 * a + b] + pn[6 * b + a]) * 0.5;
}

/* the per-model PDA with the assignment's weights p_pair (n, q) and p_seen (n,), the model probabilities
 * from each model's likelihood relative to the combined prediction's (KalmanBank._imm_update) */
int flowears_kalman_imm_update(int64_t n, int64_t q, double *x, double *P, double *xm, double *Pm, double *mu,
                               double r2, const double *obs, const double *p_pair, const double *p_seen)
{
    double *scratch = (double *)malloc(sizeof(double) * (size_t)(3 * q + 3 * q));
    if (!scratch) return -1;
    double *lc = scratch, *lm = scratch + q, *innov = scratch + 3 * q;
    for (int64_t t = 0; t < n; t++) {
        const double *w = p_pair + q * t;
        log_density_row(x + 6 * t, P + 36 * t, 6, r2, obs, q, lc);
        double lik[2];
        for (int j = 0; j < 2; j++) {
            log_density_row(xm + 6 * (j * n + t), Pm + 36 * (j * n + t), 6, r2, obs, q, lm + q * j);
            double acc = 0.0;
            for (int64_t o = 0; o < q; o++) acc += w[o] * exp(fmin(lm[q * j + o] - lc[o], 50.0));
            lik[j] = (1.0 - p_seen[t]) + acc;
        }
        double m0 = mu[2 * t] * lik[0], m1 = mu[2 * t + 1] * lik[1];
        const double total = m0 + m1;
        if (total > 0.0) {
            mu[2 * t] = m0 / total;
            mu[2 * t + 1] = m1 / total;
        }
        for (int j = 0; j < 2; j++) {
            double *xo = xm + 6 * (j * n + t);
            pda(xo, Pm + 36 * (j * n + t), obs, q, w, p_seen[t], r2, innov);
            project(xo);
        }
    }
    free(scratch);
    combine(n, xm, Pm, mu, x, P);
    return 0;
}
