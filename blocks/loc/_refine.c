/* The grid search and off-grid refinement of blocks/loc/srp_phat.py, one frame at a time, in C.
 *
 * Every value is the float64 operation of the numpy path, in the same order (the comments name the numpy
 * function each piece reproduces), so both give the same bits: built with -ffp-contract=off (no fused
 * multiply-adds) and without -ffast-math, every +, -, *, / and sqrt rounds as numpy's do, and hypot and
 * floor are libm's, as numpy's.  Called through ctypes (blocks/loc/compiled.py), from the library
 * flowears.blocks._native (blocks/native.py).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* numpy's pairwise sum of n <= 128 values (srp_phat.pair_sum): eight partial sums, a tree, then the rest */
static double pair_sum(const double *x, int64_t n)
{
    if (n < 8) {
        double s = x[0];
        for (int64_t i = 1; i < n; i++) s += x[i];
        return s;
    }
    double a[8];
    for (int k = 0; k < 8; k++) a[k] = x[k];
    int64_t m = n - n % 8;
    for (int64_t i = 8; i < m; i += 8)
        for (int k = 0; k < 8; k++) a[k] += x[i + k];
    double s = ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
    for (int64_t i = m; i < n; i++) s += x[i];
    return s;
}

/* grid.tangent_basis */
static void tangent_basis(const double *u, double *e1, double *e2)
{
    double x = u[0], y = u[1], z = u[2];
    if (fabs(x) > 0.9) { e1[0] = -z; e1[1] = 0.0; e1[2] = x; }
    else { e1[0] = 0.0; e1[1] = z; e1[2] = -y; }
    double norm = sqrt((e1[0] * e1[0] + e1[1] * e1[1]) + e1[2] * e1[2]);
    e1[0] /= norm; e1[1] /= norm; e1[2] /= norm;
    double a = e1[0], b = e1[1], c = e1[2];
    e2[0] = y * c - z * b;
    e2[1] = z * a - x * c;
    e2[2] = x * b - y * a;
}

/* the four lags Catmull-Rom reads around fractional lag x of one pair's correlation, and the fraction */
static double taps(const float *row, double x, int64_t lags, double v[4])
{
    double lo = floor(x);
    if (!(lo >= 1.0)) lo = 1.0;                  /* numpy's fmax (NaN too: no index out of the array) */
    if (lo > lags - 3.0) lo = lags - 3.0;
    int64_t i = (int64_t)lo;
    v[0] = row[i - 1]; v[1] = row[i]; v[2] = row[i + 1]; v[3] = row[i + 2];
    return x - lo;
}

/* Catmull-Rom's coefficients c1, c2, c3 of lags v = (i - 1, i, i + 1, i + 2) (the numpy path writes some
   products and sums with their operands the other way round: the same bits) */
static void cubic(const double v[4], double c[3])
{
    double vm = v[0], v0 = v[1], v1 = v[2], v2 = v[3];
    c[0] = (v1 - vm) * 0.5;
    c[1] = ((vm - v0 * 2.5) + v1 * 2.0) - v2 * 0.5;
    c[2] = (v0 - v1) * 1.5 + (v2 - vm) * 0.5;
}

typedef struct {
    const float *r;            /* (T, P, L) */
    int64_t pairs_n, lags;
    const double *cols;        /* (3, P): pair vectors / c */
    const int64_t *pairs;      /* (P, 2) */
    const double *positions;   /* (M, 3) / c */
    int64_t mics;
    const double *centre;      /* (3,) / c */
    double rho, lag0, step, inv, inv2, step2;
    double *terms;             /* (7, P) scratch */
    double *mic;               /* (6, M) scratch */
} Ctx;

/* srp_phat._energy_derivatives (plane waves): out = energy, g1, g2, h11, h12, h22 */
static void plane_derivatives(const Ctx *c, const float *rt, const double *u, const double *e1, const double *e2,
                              double *out)
{
    int64_t np_ = c->pairs_n;
    double *t = c->terms;
    for (int64_t p = 0; p < np_; p++) {
        double dx = c->cols[p], dy = c->cols[np_ + p], dz = c->cols[2 * np_ + p];
        double g1 = (e1[0] * dx + e1[1] * dy) + e1[2] * dz;
        double g2 = (e2[0] * dx + e2[1] * dy) + e2[2] * dz;
        double tau = (u[0] * dx + u[1] * dy) + u[2] * dz;
        double x = tau - c->lag0;
        x *= c->inv;
        double v[4], k[3];
        double f = taps(rt + p * c->lags, x, c->lags, v);
        cubic(v, k);
        double v0 = v[1], c1 = k[0], c2 = k[1], c3 = k[2];
        double poly0 = ((f * 1.0) * c3 + c2) * f + c1;
        double poly1 = ((f * 3.0) * c3 + c2 * 2.0) * f + c1;
        double poly2 = (f * 6.0) * c3 + c2 * 2.0;
        t[p] = poly0 * f + v0;
        double d1 = poly1 * c->inv, d2 = poly2 * c->inv2;
        t[np_ + p] = d1 * g1;
        t[2 * np_ + p] = d1 * g2;
        t[6 * np_ + p] = d1 * tau;
        double a = d2 * g1;
        t[3 * np_ + p] = a * g1;
        t[4 * np_ + p] = a * g2;
        double b = d2 * g2;
        t[5 * np_ + p] = b * g2;
    }
    double s6 = pair_sum(t + 6 * np_, np_);
    for (int k = 0; k < 6; k++) out[k] = pair_sum(t + k * np_, np_);
    out[3] -= s6;
    out[5] -= s6;
}

/* srp_phat._energy_at (plane waves) */
static double plane_energy(const Ctx *c, const float *rt, const double *u)
{
    int64_t np_ = c->pairs_n;
    double *vals = c->terms;
    for (int64_t p = 0; p < np_; p++) {
        double tau = (u[0] * c->cols[p] + u[1] * c->cols[np_ + p]) + u[2] * c->cols[2 * np_ + p];
        double x = tau - c->lag0;
        x *= c->inv;
        double v[4], k[3];
        double f = taps(rt + p * c->lags, x, c->lags, v);
        cubic(v, k);
        double v0 = v[1], c1 = k[0], c2 = k[1], c3 = k[2];
        vals[p] = ((f * c3 + c2) * f + c1) * f + v0;
    }
    return pair_sum(vals, np_);
}

/* each microphone's travel time from the near-field source at u (srp_phat.travel_times) and, with
   derivatives, its derivatives on the tangent plane (srp_phat._near_energy_derivatives) */
static void mic_geometry(const Ctx *c, const double *u, const double *e1, const double *e2, int derivatives)
{
    double rho = c->rho;
    double s0 = c->centre[0] + rho * u[0], s1 = c->centre[1] + rho * u[1], s2 = c->centre[2] + rho * u[2];
    int64_t mm = c->mics;
    for (int64_t m = 0; m < mm; m++) {
        double d0 = s0 - c->positions[3 * m], d1 = s1 - c->positions[3 * m + 1], d2 = s2 - c->positions[3 * m + 2];
        double dist = sqrt((d0 * d0 + d1 * d1) + d2 * d2);
        c->mic[m] = dist;
        if (!derivatives) continue;
        double n0 = d0 / dist, n1 = d1 / dist, n2 = d2 / dist;
        double a = (n0 * e1[0] + n1 * e1[1]) + n2 * e1[2];
        double b = (n0 * e2[0] + n1 * e2[1]) + n2 * e2[2];
        double w = (n0 * u[0] + n1 * u[1]) + n2 * u[2];
        double rho2 = (rho * rho) / dist;
        c->mic[mm + m] = rho * a;
        c->mic[2 * mm + m] = rho * b;
        c->mic[3 * mm + m] = rho2 * (1.0 - a * a) - rho * w;
        c->mic[4 * mm + m] = ((-rho2) * a) * b;
        c->mic[5 * mm + m] = rho2 * (1.0 - b * b) - rho * w;
    }
}

/* srp_phat._near_energy_derivatives */
static void near_derivatives(const Ctx *c, const float *rt, const double *u, const double *e1, const double *e2,
                             double *out)
{
    int64_t np_ = c->pairs_n, mm = c->mics;
    double *t = c->terms, *mic = c->mic;
    mic_geometry(c, u, e1, e2, 1);
    for (int64_t p = 0; p < np_; p++) {
        int64_t i = c->pairs[2 * p], j = c->pairs[2 * p + 1];
        double tau = mic[i] - mic[j];
        double t1 = mic[mm + i] - mic[mm + j], t2 = mic[2 * mm + i] - mic[2 * mm + j];
        double t11 = mic[3 * mm + i] - mic[3 * mm + j], t12 = mic[4 * mm + i] - mic[4 * mm + j];
        double t22 = mic[5 * mm + i] - mic[5 * mm + j];
        double v[4], k[3];
        double f = taps(rt + p * c->lags, (tau - c->lag0) / c->step, c->lags, v);
        cubic(v, k);
        double v0 = v[1], c1 = k[0], c2 = k[1], c3 = k[2];
        double d1 = (c1 + f * (2.0 * c2 + (3.0 * f) * c3)) / c->step;
        double d2 = (2.0 * c2 + (6.0 * f) * c3) / c->step2;
        t[p] = v0 + f * (c1 + f * (c2 + f * c3));
        t[np_ + p] = d1 * t1;
        t[2 * np_ + p] = d1 * t2;
        t[3 * np_ + p] = (d2 * t1) * t1 + d1 * t11;
        t[4 * np_ + p] = (d2 * t1) * t2 + d1 * t12;
        t[5 * np_ + p] = (d2 * t2) * t2 + d1 * t22;
    }
    for (int k = 0; k < 6; k++) out[k] = pair_sum(t + k * np_, np_);
}

/* srp_phat._energy_at (near field) */
static double near_energy(const Ctx *c, const float *rt, const double *u)
{
    int64_t np_ = c->pairs_n;
    double *vals = c->terms;
    mic_geometry(c, u, u, u, 0);
    for (int64_t p = 0; p < np_; p++) {
        double tau = c->mic[c->pairs[2 * p]] - c->mic[c->pairs[2 * p + 1]];
        double v[4], k[3];
        double f = taps(rt + p * c->lags, (tau - c->lag0) / c->step, c->lags, v);
        cubic(v, k);
        double v0 = v[1], c1 = k[0], c2 = k[1], c3 = k[2];
        vals[p] = v0 + f * (c1 + f * (c2 + f * c3));
    }
    return pair_sum(vals, np_);
}

static void derivatives(const Ctx *c, int near, const float *rt, const double *u, const double *e1,
                        const double *e2, double *out)
{
    if (near) near_derivatives(c, rt, u, e1, e2, out);
    else plane_derivatives(c, rt, u, e1, e2, out);
}

/* srp_phat._refine_numpy, frame by frame: Newton's method on the sphere with a trust region.
   scalars: lag0, step, 1 / step, 1 / step^2, step^2, rho, spacing (the last four computed in Python, as
   the numpy path has them).  Returns 0, or -1 if the scratch could not be allocated. */
int flowears_refine(const float *r, int64_t frames, int64_t pairs_n, int64_t lags, const double *u0, int near,
                    const double *cols, const int64_t *pairs, const double *positions, int64_t mics,
                    const double *centre, const double *scalars, int64_t steps, double *out_u, float *out_e)
{
    Ctx c = {r, pairs_n, lags, cols, pairs, positions, mics, centre, scalars[5], scalars[0], scalars[1],
             scalars[2], scalars[3], scalars[4], NULL, NULL};
    double spacing = scalars[6];
    c.terms = (double *)malloc(sizeof(double) * 7 * (size_t)pairs_n);
    c.mic = (double *)malloc(sizeof(double) * 6 * (size_t)(mics > 0 ? mics : 1));
    if (!c.terms || !c.mic) { free(c.terms); free(c.mic); return -1; }
    double max_radius = 2 * spacing;
    for (int64_t t = 0; t < frames; t++) {
        const float *rt = r + t * pairs_n * lags;
        double u[3], e1[3], e2[3], cand[3], k1[3], k2[3], state[6], nw[6];
        memcpy(u, u0 + 3 * t, sizeof u);
        tangent_basis(u, e1, e2);
        derivatives(&c, near, rt, u, e1, e2, state);
        double radius = spacing / 2;
        int done = 0;
        for (int64_t k = 0; k < steps; k++) {
            double val = state[0], g1 = state[1], g2 = state[2], h11 = state[3], h12 = state[4], h22 = state[5];
            double det = h11 * h22 - h12 * h12;
            int concave = h11 < 0 && det > 0;
            double safe = concave ? det : 1.0;
            double s0 = (h12 * g2 - h22 * g1) / safe;
            double s1 = (h12 * g1 - h11 * g2) / safe;
            double norm = hypot(s0, s1);
            if (!(norm >= 1e-300)) norm = isnan(norm) ? norm : 1e-300;      /* numpy's maximum */
            int newton = concave && norm <= radius;
            if (!newton) {
                double scale;
                if (concave) scale = radius / norm;
                else {
                    double gnorm = hypot(g1, g2);
                    if (!(gnorm >= 1e-300)) gnorm = isnan(gnorm) ? gnorm : 1e-300;
                    scale = radius / gnorm;
                    s0 = g1;
                    s1 = g2;
                }
                s0 *= scale;
                s1 *= scale;
            }
            for (int i = 0; i < 3; i++) cand[i] = (u[i] + s0 * e1[i]) + s1 * e2[i];
            double cn = sqrt((cand[0] * cand[0] + cand[1] * cand[1]) + cand[2] * cand[2]);
            for (int i = 0; i < 3; i++) cand[i] /= cn;
            if (k == steps - 1) {            /* the last step needs only the energy */
                double e = near ? near_energy(&c, rt, cand) : plane_energy(&c, rt, cand);
                if (e >= val) { memcpy(out_u + 3 * t, cand, sizeof cand); out_e[t] = (float)e; }
                else { memcpy(out_u + 3 * t, u, sizeof u); out_e[t] = (float)val; }
                done = 1;
                break;
            }
            tangent_basis(cand, k1, k2);
            derivatives(&c, near, rt, cand, k1, k2, nw);
            if (nw[0] >= val) {
                memcpy(u, cand, sizeof u); memcpy(e1, k1, sizeof e1); memcpy(e2, k2, sizeof e2);
                memcpy(state, nw, sizeof state);
                if (!newton) radius = fmin(2 * radius, max_radius);
            } else {
                radius = radius / 2;
            }
        }
        if (!done) { memcpy(out_u + 3 * t, u, sizeof u); out_e[t] = (float)state[0]; }
    }
    free(c.terms);
    free(c.mic);
    return 0;
}

/* ---------------------------------------------------------------- the grid search (float32, as numpy) */

/* numpy's pairwise sum of n <= 128 float32 values x[0], x[stride], ... (srp_phat.pair_sum) */
static float pair_sum_f(const float *x, int64_t n, int64_t stride)
{
    if (n < 8) {
        float s = x[0];
        for (int64_t i = 1; i < n; i++) s += x[i * stride];
        return s;
    }
    float a[8];
    for (int k = 0; k < 8; k++) a[k] = x[k * stride];
    int64_t m = n - n % 8;
    for (int64_t i = 8; i < m; i += 8)
        for (int k = 0; k < 8; k++) a[k] += x[(i + k) * stride];
    float s = ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
    for (int64_t i = m; i < n; i++) s += x[i * stride];
    return s;
}

/* numpy's maximum: NaN wins */
static inline float np_max(float a, float b) { return (a >= b || a != a) ? a : b; }

/* srp_phat._coarse_bounds, frame by frame (for few frames; numpy's frame-minor tables are faster for many):
   bound (T, Gc) from r (T, P, L).  win_a, win_b (W,): the rows of the range-maximum table of levels 1 and up
   of each distinct window; which (P * Gc,): each pair's and cell's window, pair-major.  Returns 0, or -1
   without memory. */
int flowears_coarse_bounds(const float *r, int64_t frames, int64_t pairs_n, int64_t lags, int64_t levels,
                           const int64_t *win_a, const int64_t *win_b, int64_t windows, const int64_t *which,
                           int64_t cells, float *bound)
{
    int64_t n = pairs_n * lags;
    float *table = (float *)malloc(sizeof(float) * (size_t)((levels - 1) * n));
    float *va = (float *)malloc(sizeof(float) * (size_t)windows);
    float *col = (float *)malloc(sizeof(float) * (size_t)pairs_n);
    if (!table || !va || !col) { free(table); free(va); free(col); return -1; }
    for (int64_t t = 0; t < frames; t++) {
        const float *flat = r + t * n;
        for (int64_t i = 0; i < n - 1; i++) table[i] = np_max(flat[i], flat[i + 1]);
        table[n - 1] = flat[n - 1];
        for (int64_t j = 1; j < levels - 1; j++) {
            int64_t s = (int64_t)1 << j;
            const float *prev = table + (j - 1) * n;
            float *cur = table + j * n;
            int64_t m = n - s > 0 ? n - s : 0;
            for (int64_t i = 0; i < m; i++) cur[i] = np_max(prev[i], prev[i + s]);
            for (int64_t i = m; i < n; i++) cur[i] = prev[i];
        }
        for (int64_t w = 0; w < windows; w++) va[w] = np_max(table[win_a[w]], table[win_b[w]]);
        for (int64_t g = 0; g < cells; g++) {
            for (int64_t p = 0; p < pairs_n; p++) col[p] = va[which[p * cells + g]];
            bound[t * cells + g] = pair_sum_f(col, pairs_n, 1);
        }
    }
    free(table);
    free(va);
    free(col);
    return 0;
}

/* the best fine point of cells order[k0:k1] of frame rt (srp_phat._best_of with cells): energies by linear
   interpolation of the correlations, summed over pairs; the first maximum (numpy's argmax, NaN first) */
static void best_of_cells(const float *rt, const int64_t *order, int64_t k0, int64_t k1, int64_t members_n,
                          int64_t pairs_n, const int64_t *cell_index, const float *cell_frac, const int64_t *members,
                          float *vals, int64_t *best_idx, float *best_e)
{
    int have = 0, nan_found = 0;
    float best = 0.0f;
    int64_t idx = -1;
    for (int64_t k = k0; k < k1 && !nan_found; k++) {
        int64_t cell = order[k];
        for (int64_t m = 0; m < members_n; m++) {
            const int64_t *ix = cell_index + (cell * members_n + m) * pairs_n;
            const float *fr = cell_frac + (cell * members_n + m) * pairs_n;
            for (int64_t p = 0; p < pairs_n; p++) {
                float v0 = rt[ix[p]], v1 = rt[ix[p] + 1];
                v1 -= v0;
                v1 *= fr[p];
                v1 += v0;
                vals[p] = v1;
            }
            float e = pair_sum_f(vals, pairs_n, 1);
            if (!have || e > best || (e != e)) {
                best = e;
                idx = members[cell * members_n + m];
                have = 1;
                if (e != e) { nan_found = 1; break; }
            }
        }
    }
    *best_idx = idx;
    *best_e = best;
}

/* srp_phat.search's branch and bound over the cells in the order of their bounds, frame by frame: the index
   of each frame's best fine point.  bound (T, Gc), order (T, cap): the cells by decreasing bound. */
int flowears_fine_search(const float *r, int64_t frames, int64_t pairs_n, int64_t lags, const float *bound,
                         int64_t cells, const int64_t *order, int64_t cap, int64_t candidates,
                         const int64_t *cell_index, const float *cell_frac, const int64_t *members,
                         int64_t members_n, int64_t *out_idx)
{
    float *vals = (float *)malloc(sizeof(float) * (size_t)pairs_n);
    if (!vals) return -1;
    for (int64_t t = 0; t < frames; t++) {
        const float *rt = r + t * pairs_n * lags;
        const int64_t *ord = order + t * cap;
        int64_t k = candidates < cap ? candidates : cap;
        int64_t idx;
        float best;
        best_of_cells(rt, ord, 0, k, members_n, pairs_n, cell_index, cell_frac, members, vals, &idx, &best);
        while (k < cap) {
            if (!(bound[t * cells + ord[k]] > best)) break;
            int64_t k2 = k + candidates < cap ? k + candidates : cap;
            int64_t i2;
            float e2;
            best_of_cells(rt, ord, k, k2, members_n, pairs_n, cell_index, cell_frac, members, vals, &i2, &e2);
            if (e2 > best) { idx = i2; best = e2; }
            k = k2;
        }
        out_idx[t] = idx;
    }
    free(vals);
    return 0;
}

/* ---------------------------------------------------------------- removal of a found source (CLEAN) */

/* srp_phat.remove_source after the microphones' cosines and sines (numpy's float32 cos and sin, which libm
   does not reproduce): per frame t and bin k, the pairs' c = cos(w tau_ij) and s = sin(w tau_ij) as
   srp_phat.pair_products forms them, the steered cross-spectrum mean_p(cr c - ci s) (numpy's mean over
   the leading axis: a sequential sum, then / P), floored at 0, capped by the source's share of the mean
   weight, and cr -= c amp, ci += s amp, in place.  cr, ci (P, T, Kb); cm, sm (M, T, Kb); mean_mag (T, Kb);
   total, energy (T,).  Every operation float32, as numpy's (numpy's maximum and minimum: NaN wins). */
int flowears_clean(float *cr, float *ci, const float *cm, const float *sm, const float *mean_mag,
                   const float *total, const float *energy, const int64_t *pairs, int64_t pairs_n, int64_t frames,
                   int64_t bins, float eps)
{
    float *c = (float *)malloc(sizeof(float) * (size_t)(2 * pairs_n * bins));
    float *amp = (float *)malloc(sizeof(float) * (size_t)bins);
    if (!c || !amp) { free(c); free(amp); return -1; }
    float *sn = c + pairs_n * bins;
    int64_t tk = frames * bins;
    for (int64_t t = 0; t < frames; t++) {
        for (int64_t p = 0; p < pairs_n; p++) {
            const float *ci_ = cm + pairs[2 * p] * tk + t * bins, *si_ = sm + pairs[2 * p] * tk + t * bins;
            const float *cj = cm + pairs[2 * p + 1] * tk + t * bins, *sj = sm + pairs[2 * p + 1] * tk + t * bins;
            float *cp = c + p * bins, *sp = sn + p * bins;
            for (int64_t k = 0; k < bins; k++) {
                float a = sj[k] * si_[k];
                a += cj[k] * ci_[k];
                cp[k] = a;
                float b = sj[k] * ci_[k];
                b -= cj[k] * si_[k];
                sp[k] = b;
            }
        }
        for (int64_t k = 0; k < bins; k++) amp[k] = 0.0f;
        for (int64_t p = 0; p < pairs_n; p++) {
            const float *rr = cr + p * tk + t * bins, *ii = ci + p * tk + t * bins;
            const float *cp = c + p * bins, *sp = sn + p * bins;
            for (int64_t k = 0; k < bins; k++) {
                float prod = rr[k] * cp[k];
                prod -= ii[k] * sp[k];
                amp[k] = p == 0 ? prod : amp[k] + prod;
            }
        }
        float e = energy[t];
        e = (e >= 0.0f || e != e) ? e : 0.0f;
        float scale = e * (float)bins;
        float tot = total[t];
        tot = (tot >= eps || tot != tot) ? tot : eps;
        float ratio = scale / tot;
        for (int64_t k = 0; k < bins; k++) {
            float steered = amp[k] / (float)pairs_n;
            steered = (steered >= 0.0f || steered != steered) ? steered : 0.0f;
            float share = mean_mag[t * bins + k] * ratio;
            amp[k] = (steered <= share || steered != steered) ? steered : share;
        }
        for (int64_t p = 0; p < pairs_n; p++) {
            float *rr = cr + p * tk + t * bins, *ii = ci + p * tk + t * bins;
            const float *cp = c + p * bins, *sp = sn + p * bins;
            for (int64_t k = 0; k < bins; k++) {
                rr[k] -= cp[k] * amp[k];
                ii[k] += sp[k] * amp[k];
            }
        }
    }
    free(c);
    free(amp);
    return 0;
}
