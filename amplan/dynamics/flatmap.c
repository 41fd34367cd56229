/* In the temporal search, replaces the numpy flatness map: 1.7x faster (bench numpy_reference).
 *
 * amplan's flatness map and Table I margins over N samples of a dilated path, in C.
 *
 * The same computation as the numpy reference (constraints.path_jets, flatness.partial_kinematics
 * and complete, vdyn.VDyn.chain / accelerate / rnea, SegmentConstraints._kinematic_values and
 * _input_values), one sample at a time instead of one numpy call per operation over all samples.
 * tests/test_native.py compares the two on every shipped vehicle and on synthetic arms with
 * prismatic and tilted joints. Built and loaded by amplan/native/flatmap.py (gcc, cached).
 *
 * Layout of the parameters (packed by flatmap.py, `_pack`):
 *   ints  I: k, nrot, nbox, nhalf, nsolid, ngroup, revolute[k]
 *   reals P: G, m_t (vehicle), m_t (chain), free-fall tolerance, base mass, base CoM (3),
 *            base inertia (9, row-major); per joint: R0a (3), R0 (9), R0K (9), R0K2 (9), p0 (3),
 *            mass, CoM (3), inertia (9); the facets of the rotors' wrench zonotope nhalf × (u (4),
 *            b) (vehicle.allocation: rotor margin = b − u·[f_t, τ_b]); Σ f_max;
 *            τ_b max (3); η lower, upper, velocity lower, upper, effort lower, upper (k each);
 *            tilt; base velocity (3);
 *            body rate (3); boxes nbox × (lo (3), hi (3), half (3)) as the mission gives them;
 *            the vehicle's solids nsolid × (frame, kind, group, a (3), b (3), M (9, row-major),
 *            r, t) (vehicle.geometry).
 * Path: X (P pieces, m + 1, 5·n_out) the stacked control points of σ_u … σ_u'''' (w.r.t. s),
 * breaks (P + 1). n_out = 4 + k: CoM position (3), yaw, joints.
 * Tables (row-major, one row per sample), columns as the labels of the numpy reference:
 *   kin: corridor (6 per solid group, if nbox) | joint position (2k) | joint velocity (k) |
 *        tilt (2) | base velocity (3) | body rate (3)
 *   inp: rotor thrust (nhalf) | total thrust (2) | body torque (3) | joint torque (k)
 * Return: 0, or 1 (a non-finite σ-jet; *bad = its sample) or 2 (free fall: p̈_z + g ≤ tol·g;
 * *bad = the first such sample), the checks in the order of the reference.
 */
#include <math.h>
#include <stddef.h>

#define MAXK 32
#define MAXG (MAXK + 2)
#define JSTRIDE 46
#define PSTRIDE 20

typedef struct {
    int k, nrot, nbox, nhalf, nsolid, ngroup;
    const int *rev;
    double g, m_t, m_chain, ff_tol, mb;
    const double *cb, *Ib, *joints, *half, *tau_max, *lower, *upper, *vel_lo, *vel_hi, *eff_lo,
        *eff_hi,
        *base_vel, *body_rate, *boxes, *solids;
    double ft_max, tilt;
} Veh;

static void unpack(const int *I, const double *P, Veh *v) {
    int k = I[0];
    v->k = k;
    v->nrot = I[1];
    v->nbox = I[2];
    v->nhalf = I[3];
    v->nsolid = I[4];
    v->ngroup = I[5];
    v->rev = I + 6;
    v->g = P[0];
    v->m_t = P[1];
    v->m_chain = P[2];
    v->ff_tol = P[3];
    v->mb = P[4];
    v->cb = P + 5;
    v->Ib = P + 8;
    const double *q = P + 17;
    v->joints = q;
    q += JSTRIDE * k;
    v->half = q;
    q += 5 * v->nhalf;
    v->ft_max = *q++;
    v->tau_max = q;
    q += 3;
    v->lower = q;
    q += k;
    v->upper = q;
    q += k;
    v->vel_lo = q;
    q += k;
    v->vel_hi = q;
    q += k;
    v->eff_lo = q;
    q += k;
    v->eff_hi = q;
    q += k;
    v->tilt = *q++;
    v->base_vel = q;
    q += 3;
    v->body_rate = q;
    q += 3;
    v->boxes = q;
    q += 9 * v->nbox;
    v->solids = q;
}

/* joint j's fields */
#define J_R0A(v, j) ((v)->joints + JSTRIDE * (j))
#define J_R0(v, j) ((v)->joints + JSTRIDE * (j) + 3)
#define J_R0K(v, j) ((v)->joints + JSTRIDE * (j) + 12)
#define J_R0K2(v, j) ((v)->joints + JSTRIDE * (j) + 21)
#define J_P0(v, j) ((v)->joints + JSTRIDE * (j) + 30)
#define J_MASS(v, j) ((v)->joints[JSTRIDE * (j) + 33])
#define J_COM(v, j) ((v)->joints + JSTRIDE * (j) + 34)
#define J_I(v, j) ((v)->joints + JSTRIDE * (j) + 37)

static inline double dot3(const double *a, const double *b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline void cross3(const double *a, const double *b, double *o) {
    double x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2],
           z = a[0] * b[1] - a[1] * b[0];
    o[0] = x;
    o[1] = y;
    o[2] = z;
}

/* o = M x, M row-major 3 × 3 */
static inline void mv3(const double *M, const double *x, double *o) {
    double a = M[0] * x[0] + M[1] * x[1] + M[2] * x[2], b = M[3] * x[0] + M[4] * x[1] + M[5] * x[2],
           c = M[6] * x[0] + M[7] * x[1] + M[8] * x[2];
    o[0] = a;
    o[1] = b;
    o[2] = c;
}

/* o = Mᵀ x */
static inline void mtv3(const double *M, const double *x, double *o) {
    double a = M[0] * x[0] + M[3] * x[1] + M[6] * x[2], b = M[1] * x[0] + M[4] * x[1] + M[7] * x[2],
           c = M[2] * x[0] + M[5] * x[1] + M[8] * x[2];
    o[0] = a;
    o[1] = b;
    o[2] = c;
}

/* O = A B (row-major 3 × 3) */
static inline void mm3(const double *A, const double *B, double *O) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            O[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

/* piece of s: searchsorted(breaks, s, "right") − 1, clipped to [0, P − 1] (PiecewisePath.locate) */
static int piece_of(const double *breaks, int npieces, double s) {
    if (npieces <= 1) return 0;
    if (s < 0.0) s = 0.0;
    if (s > 1.0) s = 1.0;
    int lo = 0, hi = npieces + 1;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (breaks[mid] <= s) lo = mid + 1;
        else hi = mid;
    }
    int j = lo - 1;
    if (j < 0) j = 0;
    if (j > npieces - 1) j = npieces - 1;
    return j;
}

/* σ-jets of one sample in piece j: jet[d·n_out + c], d = 0 … 4 (time derivatives, `scale`) */
static void path_jet(const double *X, const double *breaks, int npieces, int j, int m, int nout,
                     double s, const double *binom, const double *scale, double *jet) {
    if (s < 0.0) s = 0.0;
    if (s > 1.0) s = 1.0;
    double u = (s - breaks[j]) / (breaks[j + 1] - breaks[j]);
    if (npieces == 1) u = s;
    double up[64], vp[64], b[64];
    up[0] = 1.0;
    vp[0] = 1.0;
    for (int i = 1; i <= m; i++) {
        up[i] = up[i - 1] * u;
        vp[i] = vp[i - 1] * (1.0 - u);
    }
    for (int i = 0; i <= m; i++) b[i] = binom[i] * up[i] * vp[m - i];
    int w = 5 * nout;
    const double *Xp = X + (size_t)j * (m + 1) * w;
    for (int c = 0; c < w; c++) jet[c] = 0.0;
    for (int i = 0; i <= m; i++) {
        const double *row = Xp + (size_t)i * w;
        double bi = b[i];
        for (int c = 0; c < w; c++) jet[c] += bi * row[c];
    }
    for (int d = 1; d < 5; d++)
        for (int c = 0; c < nout; c++) jet[d * nout + c] *= scale[d];
}

/* the margin of x in [lo, hi] (lo < 0 < hi), each side over its own limit (constraints.py
 * range_margin): (hi − x)/hi for x ≥ 0, (x − lo)/(−lo) below */
static inline double range_margin(double x, double lo, double hi) {
    double a = (x - lo) / (-lo), b = (hi - x) / hi;
    return a < b ? a : b;
}

/* per solid group, the smallest and largest world coordinate of its solids (vehicle.geometry
 * world_bounds): R (row-major R_eb), pos (p_eb), Rj / pj the joint frames in B */
static void solid_bounds(const Veh *v, const double *R, const double *pos, double Rj[][9],
                         double pj[][3], double lo[][3], double hi[][3]) {
    double FR[MAXK + 1][9], Fp[MAXK + 1][3]; /* world frames, B first, computed when first used */
    int have[MAXK + 1];
    for (int f = 0; f <= v->k; f++) have[f] = 0;
    double last_n[3] = {0.0, 0.0, 0.0}, last_e[3] = {0.0, 0.0, 0.0};
    const double *last_M = NULL; /* a disc's extents are reused for the next one alike */
    double prev_c[3] = {0.0, 0.0, 0.0};
    int last_f = -2;
    for (int g = 0; g < v->ngroup; g++)
        for (int i = 0; i < 3; i++) {
            lo[g][i] = INFINITY;
            hi[g][i] = -INFINITY;
        }
    for (int n = 0; n < v->nsolid; n++) {
        const double *sd = v->solids + PSTRIDE * n;
        int frame = (int)sd[0], kind = (int)sd[1], g = (int)sd[2];
        const double *a = sd + 3, *b = sd + 6, *M = sd + 9;
        double r = sd[18], t = sd[19], c[3], l[3], h[3];
        int f = frame + 1;
        if (!have[f]) {
            if (frame < 0) {
                for (int i = 0; i < 9; i++) FR[0][i] = R[i];
                for (int i = 0; i < 3; i++) Fp[0][i] = pos[i];
            } else {
                mm3(R, Rj[frame], FR[f]);
                mv3(R, pj[frame], Fp[f]);
                for (int i = 0; i < 3; i++) Fp[f][i] += pos[i];
            }
            have[f] = 1;
        }
        const double *Rf = FR[f], *pf = Fp[f];
        if (a[0] == 0.0 && a[1] == 0.0 && a[2] == 0.0) {
            for (int i = 0; i < 3; i++) c[i] = pf[i];
        } else {
            mv3(Rf, a, c);
            for (int i = 0; i < 3; i++) c[i] += pf[i];
        }
        if (kind == 2) { /* capsule; t < 0: its end b is the previous solid's centre */
            double e[3];
            if (b[0] == a[0] && b[1] == a[1] && b[2] == a[2]) {
                for (int i = 0; i < 3; i++) e[i] = c[i];
            } else if (t < 0.0) {
                for (int i = 0; i < 3; i++) e[i] = prev_c[i];
            } else {
                mv3(Rf, b, e);
                for (int i = 0; i < 3; i++) e[i] += pf[i];
            }
            for (int i = 0; i < 3; i++) {
                l[i] = (c[i] < e[i] ? c[i] : e[i]) - r;
                h[i] = (c[i] > e[i] ? c[i] : e[i]) + r;
            }
        } else if (kind == 1) { /* disc: normal = column 0 of M */
            double ext[3];
            if (last_M != NULL && last_f == frame && M[0] == last_M[0] && M[3] == last_M[3] &&
                M[6] == last_M[6] && r == last_n[0] && t == last_n[1]) {
                for (int i = 0; i < 3; i++) ext[i] = last_e[i];
            } else {
                double nl[3] = {M[0], M[3], M[6]}, nw[3];
                mv3(Rf, nl, nw);
                for (int i = 0; i < 3; i++) {
                    double q = 1.0 - nw[i] * nw[i];
                    ext[i] = r * sqrt(q > 0.0 ? q : 0.0) + t * fabs(nw[i]);
                    last_e[i] = ext[i];
                }
                last_M = M;
                last_f = frame;
                last_n[0] = r;
                last_n[1] = t;
            }
            for (int i = 0; i < 3; i++) {
                l[i] = c[i] - ext[i];
                h[i] = c[i] + ext[i];
            }
        } else { /* box: W = Rf M (world half-edges), extent Σ_j |W_ij| */
            double W[9];
            mm3(Rf, M, W);
            for (int i = 0; i < 3; i++) {
                double ext = fabs(W[3 * i]) + fabs(W[3 * i + 1]) + fabs(W[3 * i + 2]);
                l[i] = c[i] - ext;
                h[i] = c[i] + ext;
            }
        }
        for (int i = 0; i < 3; i++) {
            if (l[i] < lo[g][i]) lo[g][i] = l[i];
            if (h[i] > hi[g][i]) hi[g][i] = h[i];
            prev_c[i] = c[i];
        }
    }
}

/* stage 1 and (inputs) stage 2 of one sample from its jet; writes the tables' rows */
static void sample(const Veh *v, const double *jet, int nout, int box, int stage, double *kr,
                   double *ir) {
    const int k = v->k;
    const double *s0 = jet, *s1 = jet + nout, *s2 = jet + 2 * nout, *s3 = jet + 3 * nout,
                 *s4 = jet + 4 * nout;
    double a[3] = {s2[0], s2[1], s2[2] + v->g};
    const double *da = s3;
    double psi = s0[3], dpsi = s1[3];
    double n = sqrt(dot3(a, a));
    double inv_n = 1.0 / n;
    double z[3] = {a[0] * inv_n, a[1] * inv_n, a[2] * inv_n};
    double dn = dot3(z, da);
    double dz[3];
    for (int i = 0; i < 3; i++) dz[i] = (da[i] - z[i] * dn) * inv_n;
    double cps = cos(psi), sps = sin(psi);
    double xb[3] = {cps * z[2], sps * z[2], -sps * z[1] - cps * z[0]};
    double nx = 1.0 / sqrt(dot3(xb, xb));
    for (int i = 0; i < 3; i++) xb[i] *= nx;
    double yb[3];
    cross3(z, xb, yb);
    /* R row-major: columns x_b, y_b, z_b */
    double R[9] = {xb[0], yb[0], z[0], xb[1], yb[1], z[1], xb[2], yb[2], z[2]};
    double ybyc = cps * yb[1] - sps * yb[0];
    double zyc = cps * z[1] - sps * z[0];
    double wx = -dot3(yb, dz);
    double wy = dot3(xb, dz);
    double xbxc = cps * xb[0] + sps * xb[1];
    double wz = (wy * zyc + dpsi * xbxc) / ybyc;
    double om[3] = {wx, wy, wz};

    const double *eta = s0 + 4, *deta = s1 + 4, *ddeta = s2 + 4;
    /* arm chain relative to B (vdyn.VDyn.chain) */
    double Rj[MAXK][9], u[MAXK][3], d[MAXK][3], e[MAXK][3], p[MAXK][3], r[MAXK][3];
    double w[MAXK][3], wp[MAXK][3], wpxd[MAXK][3], wxe[MAXK][3], dr[MAXK][3], uqd[MAXK][3];
    double c[3], dc[3] = {0.0, 0.0, 0.0};
    for (int i = 0; i < 3; i++) c[i] = v->mb * v->cb[i];
    if (k) {
        for (int i = 0; i < 3; i++) {
            u[0][i] = J_R0A(v, 0)[i];
            d[0][i] = J_P0(v, 0)[i];
        }
    }
    for (int j = 0; j < k; j++) {
        double QE[9];
        const double *R0 = J_R0(v, j);
        if (v->rev[j]) {
            double sn = sin(eta[j]), cm = 1.0 - cos(eta[j]);
            const double *K1 = J_R0K(v, j), *K2 = J_R0K2(v, j);
            for (int i = 0; i < 9; i++) QE[i] = R0[i] + K1[i] * sn + K2[i] * cm;
        } else {
            for (int i = 0; i < 9; i++) QE[i] = R0[i];
            for (int i = 0; i < 3; i++) d[j][i] += u[j][i] * eta[j];
        }
        if (j == 0) for (int i = 0; i < 9; i++) Rj[0][i] = QE[i];
        else mm3(Rj[j - 1], QE, Rj[j]);
        mv3(Rj[j], J_COM(v, j), e[j]);
        if (j + 1 < k) {
            mv3(Rj[j], J_R0A(v, j + 1), u[j + 1]);
            mv3(Rj[j], J_P0(v, j + 1), d[j + 1]);
        }
    }
    for (int j = 0; j < k; j++) {
        for (int i = 0; i < 3; i++) {
            p[j][i] = (j ? p[j - 1][i] : 0.0) + d[j][i];
            r[j][i] = p[j][i] + e[j][i];
            c[i] += J_MASS(v, j) * r[j][i];
        }
    }
    for (int i = 0; i < 3; i++) c[i] /= v->m_chain;
    for (int j = 0; j < k; j++) {
        double rv = v->rev[j] ? 1.0 : 0.0;
        for (int i = 0; i < 3; i++) {
            uqd[j][i] = u[j][i] * deta[j];
            w[j][i] = (j ? w[j - 1][i] : 0.0) + uqd[j][i] * rv;
            wp[j][i] = j ? w[j - 1][i] : 0.0;
        }
        cross3(wp[j], d[j], wpxd[j]);
        cross3(w[j], e[j], wxe[j]);
    }
    double dp_prev[3] = {0.0, 0.0, 0.0};
    for (int j = 0; j < k; j++) {
        double pr = v->rev[j] ? 0.0 : 1.0;
        for (int i = 0; i < 3; i++) {
            double dpj = (j ? dp_prev[i] : 0.0) + (wpxd[j][i] + uqd[j][i] * pr);
            dp_prev[i] = dpj;
            dr[j][i] = dpj + wxe[j][i];
            dc[i] += J_MASS(v, j) * dr[j][i];
        }
    }
    for (int i = 0; i < 3; i++) dc[i] /= v->m_chain;
    double wxc[3];
    cross3(om, c, wxc);
    double Rc[3], tmp[3], pos[3], vel[3];
    mv3(R, c, Rc);
    for (int i = 0; i < 3; i++) tmp[i] = wxc[i] + dc[i];
    double Rt[3];
    mv3(R, tmp, Rt);
    for (int i = 0; i < 3; i++) {
        pos[i] = s0[i] - Rc[i];
        vel[i] = s1[i] - Rt[i];
    }

    if (stage & 1) {
        int col = 0;
        if (v->nbox) {
            const double *bx = v->boxes + 9 * box;
            double glo[MAXG][3], ghi[MAXG][3];
            solid_bounds(v, R, pos, Rj, p, glo, ghi);
            for (int g = 0; g < v->ngroup; g++) {
                for (int i = 0; i < 3; i++) kr[col++] = (glo[g][i] - bx[i]) / bx[6 + i];
                for (int i = 0; i < 3; i++) kr[col++] = (bx[3 + i] - ghi[g][i]) / bx[6 + i];
            }
        }
        for (int j = 0; j < k; j++)
            kr[col++] = (eta[j] - v->lower[j]) / ((v->upper[j] - v->lower[j]) / 2);
        for (int j = 0; j < k; j++)
            kr[col++] = (v->upper[j] - eta[j]) / ((v->upper[j] - v->lower[j]) / 2);
        for (int j = 0; j < k; j++) kr[col++] = range_margin(deta[j], v->vel_lo[j], v->vel_hi[j]);
        double sp = R[6];
        if (sp > 1.0) sp = 1.0;
        if (sp < -1.0) sp = -1.0;
        double roll = atan2(R[7], R[8]), pitch = -asin(sp);
        kr[col++] = (v->tilt - fabs(roll)) / v->tilt;
        kr[col++] = (v->tilt - fabs(pitch)) / v->tilt;
        for (int i = 0; i < 3; i++) kr[col++] = (v->base_vel[i] - fabs(vel[i])) / v->base_vel[i];
        for (int i = 0; i < 3; i++) kr[col++] = (v->body_rate[i] - fabs(om[i])) / v->body_rate[i];
    }
    if (!(stage & 2)) return;

    /* stage 2 (flatness.complete) */
    const double *dda = s4;
    double ddpsi = s2[3];
    double ddn = dot3(dz, da) + dot3(z, dda);
    double ddz[3];
    for (int i = 0; i < 3; i++) ddz[i] = (dda[i] - 2 * dz[i] * dn - z[i] * ddn) * (1.0 / n);
    double u0 = dot3(xb, ddz) - wz * wx;
    double u1 = dot3(yb, ddz) - wz * wy;
    double ay = u0, ax = -u1;
    double ybxc = cps * yb[0] + sps * yb[1];
    double zxc = cps * z[0] + sps * z[1];
    double term = wx * wy * ybyc + wx * wz * zyc;
    double dxb_dyc = -dpsi * (wz * ybxc - wy * zxc);
    double xb_ddyc = -ddpsi * xbxc;
    double az = (ay * zyc - term - 2 * dxb_dyc - xb_ddyc) / ybyc;
    double al[3] = {ax, ay, az};

    /* accelerations of the chain (vdyn.VDyn.accelerate) */
    double dw[MAXK][3], ddr[MAXK][3], ddc[3] = {0.0, 0.0, 0.0};
    double ddp_prev[3] = {0.0, 0.0, 0.0};
    for (int j = 0; j < k; j++) {
        double rv = v->rev[j] ? 1.0 : 0.0, pr = 1.0 - rv;
        double uqdd[3], wpxu[3], dwp[3], t1[3], t2[3], t3[3], t4[3];
        for (int i = 0; i < 3; i++) uqdd[i] = u[j][i] * ddeta[j];
        cross3(wp[j], uqd[j], wpxu);
        for (int i = 0; i < 3; i++) {
            dw[j][i] = (j ? dw[j - 1][i] : 0.0) + (uqdd[i] + wpxu[i]) * rv;
            dwp[i] = j ? dw[j - 1][i] : 0.0;
        }
        cross3(dwp, d[j], t1);
        cross3(wp[j], wpxd[j], t2);
        for (int i = 0; i < 3; i++)
            ddp_prev[i] = (j ? ddp_prev[i] : 0.0) + (t1[i] + t2[i] + (2.0 * wpxu[i] + uqdd[i]) * pr);
        cross3(dw[j], e[j], t3);
        cross3(w[j], wxe[j], t4);
        for (int i = 0; i < 3; i++) {
            ddr[j][i] = ddp_prev[i] + t3[i] + t4[i];
            ddc[i] += J_MASS(v, j) * ddr[j][i];
        }
    }
    for (int i = 0; i < 3; i++) ddc[i] /= v->m_chain;
    /* classical acceleration of the base origin, in E; plus gravity, in B */
    double t1[3], t2[3], t3[3], acc[3], acc0[3];
    cross3(al, c, t1);
    for (int i = 0; i < 3; i++) tmp[i] = wxc[i] + 2 * dc[i];
    cross3(om, tmp, t2);
    for (int i = 0; i < 3; i++) t3[i] = t1[i] + t2[i] + ddc[i];
    mv3(R, t3, tmp);
    for (int i = 0; i < 3; i++) acc[i] = s2[i] - tmp[i];
    acc[2] += v->g;
    mtv3(R, acc, acc0);

    /* floating-base RNEA (vdyn.VDyn.rnea) */
    const double *cb = v->cb, *Ib = v->Ib;
    double Fb[3], Nb[3], x1[3], x2[3];
    cross3(al, cb, x1);
    cross3(om, cb, x2);
    cross3(om, x2, t1);
    for (int i = 0; i < 3; i++) Fb[i] = v->mb * (acc0[i] + x1[i] + t1[i]);
    cross3(cb, Fb, t1);
    mv3(Ib, al, t2);
    mv3(Ib, om, x1);
    cross3(om, x1, t3);
    for (int i = 0; i < 3; i++) Nb[i] = t1[i] + t2[i] + t3[i];
    double F[MAXK][3], Nj[MAXK][3];
    for (int j = 0; j < k; j++) {
        double q1[3], q2[3], q3[3], W[3], dW[3], Wl[3], dWl[3], IW[3], Nl[3];
        cross3(al, r[j], q1);
        cross3(om, r[j], q2);
        for (int i = 0; i < 3; i++) q2[i] += 2.0 * dr[j][i];
        cross3(om, q2, q3);
        for (int i = 0; i < 3; i++)
            F[j][i] = J_MASS(v, j) * (acc0[i] + q1[i] + q3[i] + ddr[j][i]);
        cross3(om, w[j], q1);
        for (int i = 0; i < 3; i++) {
            W[i] = om[i] + w[j][i];
            dW[i] = al[i] + dw[j][i] + q1[i];
        }
        mtv3(Rj[j], W, Wl);
        mtv3(Rj[j], dW, dWl);
        const double *I = J_I(v, j);
        mv3(I, dWl, Nl);
        mv3(I, Wl, IW);
        cross3(Wl, IW, q1);
        for (int i = 0; i < 3; i++) Nl[i] += q1[i];
        cross3(r[j], F[j], q2);
        mv3(Rj[j], Nl, q3);
        for (int i = 0; i < 3; i++) Nj[j][i] = q2[i] + q3[i];
    }
    double SF[3] = {0.0, 0.0, 0.0}, SN[3] = {0.0, 0.0, 0.0}, tau_eta[MAXK];
    for (int j = k - 1; j >= 0; j--) {
        for (int i = 0; i < 3; i++) {
            SF[i] = (j == k - 1) ? F[j][i] : SF[i] + F[j][i];
            SN[i] = (j == k - 1) ? Nj[j][i] : SN[i] + Nj[j][i];
        }
        if (v->rev[j]) {
            double pxs[3], mom[3];
            cross3(p[j], SF, pxs);
            for (int i = 0; i < 3; i++) mom[i] = SN[i] - pxs[i];
            tau_eta[j] = dot3(u[j], mom);
        } else {
            tau_eta[j] = dot3(u[j], SF);
        }
    }
    double tau_b[3];
    for (int i = 0; i < 3; i++) tau_b[i] = Nb[i] + (k ? SN[i] : 0.0);
    double f_t = v->m_t * n;
    int col = 0;
    /* rotor thrust: some allocation within [0, f_max] (the facets of the wrench zonotope) */
    for (int h = 0; h < v->nhalf; h++) {
        const double *u = v->half + 5 * h;
        ir[col++] = u[4] - (u[0] * f_t + u[1] * tau_b[0] + u[2] * tau_b[1] + u[3] * tau_b[2]);
    }
    ir[col++] = f_t / v->ft_max;
    ir[col++] = (v->ft_max - f_t) / v->ft_max;
    for (int i = 0; i < 3; i++) ir[col++] = (v->tau_max[i] - fabs(tau_b[i])) / v->tau_max[i];
    for (int j = 0; j < k; j++) ir[col++] = range_margin(tau_eta[j], v->eff_lo[j], v->eff_hi[j]);
}

int amplan_columns(const int *I, int *nkin, int *ninp) {
    int k = I[0], nbox = I[2], nhalf = I[3], ngroup = I[5];
    *nkin = (nbox ? 6 * ngroup : 0) + 3 * k + 8;
    *ninp = nhalf + 5 + k;
    return k <= MAXK && ngroup <= MAXG && nhalf > 0;
}

/* stage: bit 0 the kinematic table, bit 1 the input table; bit 2: jets are given (not
 * evaluated from the path). */
int amplan_flatmap(const int *I, const double *P, const double *X, const double *breaks,
                   int npieces, int order, const double *s, int N, double T, int stage,
                   double *jets, double *kin, double *inp, int *bad) {
    Veh v;
    unpack(I, P, &v);
    const int nout = 4 + v.k, w = 5 * nout;
    int nkin, ninp;
    if (!amplan_columns(I, &nkin, &ninp) || order > 63) return -1;
    if (!(stage & 4)) {
        double binom[64], scale[5];
        binom[0] = 1.0;
        for (int i = 0; i < order; i++) binom[i + 1] = binom[i] * (order - i) / (i + 1);
        for (int d = 0; d < 5; d++) scale[d] = pow(T, -(double)d);
        for (int i = 0; i < N; i++)
            path_jet(X, breaks, npieces, piece_of(breaks, npieces, s[i]), order, nout, s[i], binom,
                     scale, jets + (size_t)i * w);
    }
    for (int i = 0; i < N; i++) {
        const double *jt = jets + (size_t)i * w;
        for (int c = 0; c < w; c++) {
            if (!isfinite(jt[c])) {
                *bad = i;
                return 1;
            }
        }
    }
    for (int i = 0; i < N; i++) {
        double az = jets[(size_t)i * w + 2 * nout + 2] + v.g;
        if (!(az > v.ff_tol * v.g)) {
            *bad = i;
            return 2;
        }
    }
    for (int i = 0; i < N; i++) {
        int box = v.nbox > 1 ? piece_of(breaks, npieces, s[i]) : 0; /* one box per piece */
        sample(&v, jets + (size_t)i * w, nout, box, stage & 3,
               (stage & 1) ? kin + (size_t)i * nkin : NULL,
               (stage & 2) ? inp + (size_t)i * ninp : NULL);
    }
    return 0;
}
