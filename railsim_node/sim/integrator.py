"""HHT-alpha time stepping of the wheel-track system with Newton-Raphson on the local nonlinearities.

The system M a + C v + K u = F + f_nl(u, v) is linear except for f_nl: the wheel-rail contact
sections and the unilateral pads of hanging sleepers. Both act on a handful of DOFs ("the local
set" I). With HHT-alpha (Hilber, Hughes & Taylor 1977) the effective matrix
    K_eff = c0 M + (1 + alpha) c1 C + (1 + alpha) K
is constant, so it is factorised once, and one step is
    u* = K_eff^-1 b_n                              (one sparse LU solve, the free response)
    y = u*_I + (1 + alpha) G f_nl(y),  G = [K_eff^-1]_II   (Newton on the few local DOFs)
    u_{n+1} = u* + (1 + alpha) sum_j f_nl,j K_eff^-1 e_j  (precomputed columns of K_eff^-1)
which is exactly the monolithic Newton-Raphson solution of the implicit step, at the cost of one
solve. A Newton iteration that does not converge stops the run with a status; it never carries on.

Everything here is numba-compiled; `simulation.py` holds the Python side.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .blocklu import INDEX, solve as lu_solve
from .contact import FMA, tread_height

# Output layout of the per-wheel sample array.
W_NORMAL, W_TANGENTIAL, W_PENETRATION, W_RAIL_W, W_RAIL_V, W_RAIL_A, W_X, W_THETA, W_OMEGA, \
    W_CONTACT_LENGTH, W_FIELDS = range(11)
# Running statistics layout (per wheel, then global).
S_PEAK_F, S_PEAK_F_T, S_SUM_F, S_LOSS_START, S_LOSS_LONGEST, S_PEAK_W, S_LOSS_TOTAL, S_WHEEL_FIELDS = range(8)
G_PEAK_SLEEPER_A, G_PEAK_SLEEPER_A_T, G_NEWTON_TOTAL, G_NEWTON_MAX, G_FIELDS = range(5)

STATUS_OK, STATUS_NEWTON_FAILED = 0, 1
# The kernels allocate nothing (run_steps gets its work arrays from `scratch_buffers`), so they are
# compiled without numba's runtime (_nrt=False): with it, every array argument of every call and
# every view was reference-counted with atomic operations, 11 % of a dt 1e-5 step (perf profile).
# Index arrays the hot loops gather through are unsigned (INDEX): numba checks every signed index
# for Python's negative wraparound, which doubled the cost of the K, C product and made the LU
# substitution 40 % slower (bench: 10.4 -> 5.0 us and 11.5 -> 8.0 us a call, same results).
MAX_LOCAL = 256
CANDIDATE_GAP_M = 1e-3


@njit(cache=True, fastmath=FMA)
def hht_coefficients(dt, alpha):
    beta = (1.0 - alpha) ** 2 / 4.0
    gamma = 0.5 - alpha
    return np.array([1.0 / (beta * dt * dt), gamma / (beta * dt), 1.0 / (beta * dt),
                     1.0 / (2.0 * beta) - 1.0, gamma / beta - 1.0, dt * (gamma / (2.0 * beta) - 1.0),
                     gamma, alpha, dt])


@njit(cache=True, _nrt=False, fastmath=FMA)
def csr_matvec_add(indptr, indices, data, x, out, scale):
    for i in range(out.size):
        acc = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            acc += data[k] * x[indices[k]]
        out[i] += scale * acc


@njit(cache=True, _nrt=False, fastmath=FMA)
def kc_rhs(indptr, indices, k_val, c_val, p, q, load, fnl, alpha, pos, rhs):
    """rhs[pos[i]] = load_i - alpha fnl_i - (K p + C q)_i: the free response's right-hand side,
    written straight into the factor's order (no separate permutation pass), with C stored on K's
    sparsity pattern (one pass over both). Even and odd entries of a row go to two sums: with one,
    every entry waited for the previous one's addition."""
    one, two = INDEX(1), INDEX(2)
    for i in range(load.size):
        acc0 = 0.0
        acc1 = 0.0
        j = indptr[i]
        end = indptr[i + 1]
        while j + one < end:
            c0, c1 = indices[j], indices[j + one]
            acc0 += k_val[j] * p[c0] + c_val[j] * q[c0]
            acc1 += k_val[j + one] * p[c1] + c_val[j + one] * q[c1]
            j += two
        if j < end:
            acc0 += k_val[j] * p[indices[j]] + c_val[j] * q[indices[j]]
        rhs[pos[i]] = (load[i] - alpha * fnl[i]) - (acc0 + acc1)


@njit(cache=True, inline="always", fastmath=FMA)
def shape_values(xi, h, phi):
    """Hermite shape functions (w1, theta1, w2, theta2) of a beam element with shear parameter phi
    at xi = x / h in [0, 1], as a tuple (no array to allocate in the hot loop)."""
    s = 1.0 / (1.0 + phi)
    return (s * (2 * xi**3 - 3 * xi**2 - phi * xi + 1 + phi),
            s * h * (xi**3 - (2 + phi / 2) * xi**2 + (1 + phi / 2) * xi),
            s * (-2 * xi**3 + 3 * xi**2 + phi * xi),
            s * h * (xi**3 - (1 - phi / 2) * xi**2 - (phi / 2) * xi))


@njit(cache=True, inline="always", fastmath=FMA)
def shape4(xi, h, phi, out):
    out[0], out[1], out[2], out[3] = shape_values(xi, h, phi)


@njit(cache=True, _nrt=False, fastmath=FMA)
def rail_field_at(x, h, phi, rail_w, rail_t, field):
    """Beam field (displacement, velocity or acceleration vector) at window position x."""
    n_el = rail_w.size - 1
    e = int(math.floor(x / h))
    if e < 0 or e >= n_el:
        return 0.0
    n0, n1, n2, n3 = shape_values(x / h - e, h, phi)
    return n0 * field[rail_w[e]] + n1 * field[rail_t[e]] + n2 * field[rail_w[e + 1]] + n3 * field[rail_t[e + 1]]


@njit(cache=True, inline="always", fastmath=FMA)
def surface_at(x_world, surf, surf_origin, surf_dx):
    pos = (x_world - surf_origin) / surf_dx
    i = int(math.floor(pos))
    if i < 0 or i + 1 >= surf.size:
        return 0.0
    f = pos - i
    return (1.0 - f) * surf[i] + f * surf[i + 1]


@njit(cache=True, _nrt=False, fastmath=FMA)
def prepare_local(ufree, wheel_x, wheel_theta, window_origin, sections, tread_floor, tables, radii,
                  contact_dof, h, phi, rail_w, rail_t, surf, surf_origin, surf_dx, surf_max, gap_limit,
                  gap_r, gap_s, loc_of, loc_dofs, sec_n, sec_base, sec_tread, sec_loc, cand,
                  delta_free, cand_idx, n_cand, bounds):
    """Contact geometry of the sections and the local DOF set, for the wheel positions given.

    A section is a candidate when its penetration under the displacements `ufree` (the free
    response of the step) is above -gap_limit, more than wheel and rail can close within one step.
    `tread_floor` (a round wheel of the series' largest radius; flats only remove material) grows
    with the distance from the wheel centre, so the scan goes outwards from the centre and stops
    where even that floor is out of reach; only the remaining sections get the exact tread
    geometry. The local set holds each wheel's contact DOF, the DOFs of the elements under
    candidate sections and the hanging-sleeper pad DOFs; loc_of[dof] is the local index (reset by
    `clear_local`). cand_idx[w, :n_cand[w]] lists the candidates. Each wheel's DOFs are contiguous,
    bounds[w]..bounds[w + 1], the pads' after them (for the block Jacobian of `newton_local`).
    Returns the size of the set."""
    m = 0
    n_sec = sections.size
    bounds[0] = 0
    for w in range(wheel_x.size):
        cd = contact_dof[w]
        if loc_of[cd] < 0:
            loc_of[cd] = m
            loc_dofs[m] = cd
            m += 1
        for i in range(n_sec):
            cand[w, i] = False
            delta_free[w, i] = -1.0
        # Reach of the wheel: how far the rail top can be above the round-wheel bottom anywhere in the zone.
        lo = max(0, int(math.floor((wheel_x[w] + sections[0]) / h)))
        hi = min(rail_w.size - 1, int(math.floor((wheel_x[w] + sections[n_sec - 1]) / h)) + 1)
        w_min = 1e30
        slope = 0.0
        for node in range(lo, hi + 1):
            w_min = min(w_min, ufree[rail_w[node]])
            slope = max(slope, abs(ufree[rail_t[node]]))
        reach = ufree[cd] - w_min + slope * h / 4.0 + surf_max + gap_limit
        # First the cheap tests, in the scan order; the sections that pass wait in cand_idx for
        # their exact tread geometry, computed next in a loop of independent iterations: the
        # lookup is a long chain of dependent operations (table, asin, table, sqrt), and inside
        # the scan, with its data-dependent exits, the CPU could not overlap one section's chain
        # with the next one's.
        n_need = 0
        centre = n_sec // 2
        for direction in (1, -1):
            i = centre if direction == 1 else centre - 1
            while 0 <= i < n_sec and tread_floor[w, i] <= reach:
                x = wheel_x[w] + sections[i]
                e = int(math.floor(x / h))
                i += direction
                if e < 0 or e >= rail_w.size - 1:
                    continue
                j = i - direction
                shape4(x / h - e, h, phi, sec_n[w, j])
                surface = surface_at(window_origin + x, surf, surf_origin, surf_dx)
                gap0 = (ufree[cd] + surface - sec_n[w, j, 0] * ufree[rail_w[e]] - sec_n[w, j, 1] * ufree[rail_t[e]]
                        - sec_n[w, j, 2] * ufree[rail_w[e + 1]] - sec_n[w, j, 3] * ufree[rail_t[e + 1]])
                if gap0 - tread_floor[w, j] < -gap_limit:
                    delta_free[w, j] = gap0 - tread_floor[w, j]
                    continue
                delta_free[w, j] = gap0  # gap0, surface and the element wait in the outputs
                sec_base[w, j] = surface
                sec_loc[w, j, 1] = e
                cand_idx[w, n_need] = j
                n_need += 1
        for k in range(n_need):
            j = cand_idx[w, k]
            sec_tread[w, j] = tread_height(tables[w], radii[w], wheel_theta[w], sections[j])
        # Classify in the scan order (cand_idx is compacted in place: entry nc <= k is written
        # only after entry k is read), so the local set is numbered as the scan meets it.
        nc = 0
        for k in range(n_need):
            j = cand_idx[w, k]
            tread = sec_tread[w, j]
            gap0 = delta_free[w, j]
            sec_base[w, j] -= tread
            delta_free[w, j] = gap0 - tread
            if gap0 - tread < -gap_limit:
                continue
            cand[w, j] = True
            cand_idx[w, nc] = j
            nc += 1
            e = sec_loc[w, j, 1]
            sec_loc[w, j, 0] = loc_of[cd]
            for q, d in enumerate((rail_w[e], rail_t[e], rail_w[e + 1], rail_t[e + 1])):
                if loc_of[d] < 0:
                    loc_of[d] = m
                    loc_dofs[m] = d
                    m += 1
                sec_loc[w, j, q + 1] = loc_of[d]
        n_cand[w] = nc
        bounds[w + 1] = m
    for g in range(gap_r.size):
        for d in (gap_r[g], gap_s[g]):
            if d >= 0 and loc_of[d] < 0:
                loc_of[d] = m
                loc_dofs[m] = d
                m += 1
    bounds[wheel_x.size + 1] = m
    return m


@njit(cache=True, _nrt=False, fastmath=FMA)
def clear_local(m, loc_of, loc_dofs):
    for j in range(m):
        loc_of[loc_dofs[j]] = -1


@njit(cache=True, _nrt=False, fastmath=FMA)
def local_forces(y, m, sec_n, sec_base, sec_loc, delta_prev, cand_idx, n_cand, wheel_par, dt, static,
                 gap_r, gap_s, gap_size, pad_k, pad_c, c1, gap_dn, gap_vn,
                 loc_of, phi_out, jac_out, delta_out, force_out, with_jac=True):
    """Nonlinear forces phi(y) on the local DOFs and, if with_jac, their derivative d phi / d y.

    wheel_par[w] = (c_w ds, D). Velocities: backward difference of each section's
    penetration (sections move with the wheel); Newmark-consistent for the pads. `static`
    drops all rate terms. delta_out/force_out receive each section's penetration and force."""
    for j in range(m):
        phi_out[j] = 0.0
        if with_jac:
            for k in range(m):
                jac_out[j, k] = 0.0
    n_w = sec_base.shape[0]
    for w in range(n_w):
        cwds, hyst = wheel_par[w, 0], wheel_par[w, 1]
        for c in range(n_cand[w]):
            i = cand_idx[w, c]
            force_out[w, i] = 0.0
            lc = sec_loc[w, i, 0]
            delta = y[lc] + sec_base[w, i]
            for k in range(4):
                delta -= sec_n[w, i, k] * y[sec_loc[w, i, k + 1]]
            delta_out[w, i] = delta
            if delta <= 0.0:
                continue
            if static:
                rate, drate = 0.0, 0.0
            else:
                rate = (delta - delta_prev[w, i]) / dt
                drate = 1.0 / dt
            f = cwds * delta * (1.0 + hyst * rate)
            if f <= 0.0:
                continue
            force_out[w, i] = f
            phi_out[lc] -= f
            for k in range(4):
                phi_out[sec_loc[w, i, k + 1]] += f * sec_n[w, i, k]
            if not with_jac:
                continue
            df = cwds * (1.0 + hyst * rate) + cwds * delta * hyst * drate
            jac_out[lc, lc] -= df
            for k in range(4):
                lk = sec_loc[w, i, k + 1]
                nk = sec_n[w, i, k]
                jac_out[lc, lk] += df * nk
                jac_out[lk, lc] += df * nk
                for q in range(4):
                    jac_out[lk, sec_loc[w, i, q + 1]] -= df * nk * sec_n[w, i, q]
    for g in range(gap_r.size):
        if gap_r[g] < 0:
            continue
        lr, ls = loc_of[gap_r[g]], loc_of[gap_s[g]]
        stretch = y[lr] - y[ls]
        if static:
            rate, drate = 0.0, 0.0
        else:
            rate = c1 * (stretch - gap_dn[g]) - gap_vn[g]
            drate = c1
        linear = pad_k * stretch + pad_c * rate
        real = pad_k * (stretch - gap_size[g]) + pad_c * rate
        if stretch <= gap_size[g] or real <= 0.0:
            real = 0.0
            dcorr = pad_k + pad_c * drate
        else:
            dcorr = 0.0
        corr = linear - real
        phi_out[lr] += corr
        phi_out[ls] -= corr
        if not with_jac:
            continue
        jac_out[lr, lr] += dcorr
        jac_out[ls, ls] += dcorr
        jac_out[lr, ls] -= dcorr
        jac_out[ls, lr] -= dcorr


@njit(cache=True, _nrt=False, fastmath=FMA)
def dense_solve(a, b, lo, m):
    """Solve a[lo:m, lo:m] x = b[lo:m] in place by Gaussian elimination with partial pivoting."""
    for k in range(lo, m):
        p = k
        best = abs(a[k, k])
        for i in range(k + 1, m):
            if abs(a[i, k]) > best:
                best, p = abs(a[i, k]), i
        if p != k:
            for j in range(lo, m):
                a[k, j], a[p, j] = a[p, j], a[k, j]
            b[k], b[p] = b[p], b[k]
        piv = a[k, k]
        for i in range(k + 1, m):
            f = a[i, k] / piv
            if f != 0.0:
                for j in range(k, m):
                    a[i, j] -= f * a[k, j]
                b[i] -= f * b[k]
    for k in range(m - 1, lo - 1, -1):
        acc = b[k]
        for j in range(k + 1, m):
            acc -= a[k, j] * b[j]
        b[k] = acc / a[k, k]


@njit(cache=True, inline="always", fastmath=FMA)
def _residual(y, ystar, G, scale, phi, m, out):
    """out = y - ystar - scale G phi; returns its largest magnitude [m]."""
    worst = 0.0
    for i in range(m):
        acc = y[i] - ystar[i]
        for j in range(m):
            acc -= scale * G[i, j] * phi[j]
        out[i] = acc
        worst = max(worst, abs(acc))
    return worst


@njit(cache=True, _nrt=False, fastmath=FMA)
def newton_local(ystar, G, scale, m, tol, max_iter, sec_n, sec_base, sec_loc, delta_prev, cand_idx, n_cand,
                 wheel_par, dt, static, gap_r, gap_s, gap_size, pad_k, pad_c, c1, gap_dn, gap_vn,
                 loc_of, y, phi, jac, delta_out, force_out, resid, jmat, ytry, step, bounds):
    """Solve R(y) = y - ystar - scale G phi(y) = 0 (R in metres) by Newton-Raphson from the
    guess in y, with a backtracking line search, which keeps contact sections that switch on and
    off between iterations from making the iteration cycle. Returns the iteration count, -1 if the
    residual did not fall below tol within max_iter iterations. Trial points get forces only; the
    Jacobian is formed again only where another iteration needs it (most steps take one).

    The Jacobian is taken block by block (each wheel's DOFs, then the pads'): wheels a metre and
    more apart couple through K_eff^-1 only faintly, so this costs a few iterations at most on
    trains while the residual, and so the converged answer, stays exact. From the eighth
    iteration on the full Jacobian is used."""
    n_blocks = bounds.size - 1
    local_forces(y, m, sec_n, sec_base, sec_loc, delta_prev, cand_idx, n_cand, wheel_par, dt, static,
                 gap_r, gap_s, gap_size, pad_k, pad_c, c1, gap_dn, gap_vn, loc_of,
                 phi, jac, delta_out, force_out)
    r0 = _residual(y, ystar, G, scale, phi, m, resid)
    if r0 < tol:
        return 0
    for it in range(1, max_iter + 1):
        # J = I - scale G dphi/dy; dphi/dy is sparse (a 5x5 block per section's element and
        # wheel, and the pads), so the product runs over its nonzeros only.
        for i in range(m):
            step[i] = -resid[i]
            for j in range(m):
                jmat[i, j] = 1.0 if i == j else 0.0
        full = it >= 8
        for k in range(m):
            for j in range(m):
                d = jac[k, j]
                if d != 0.0:
                    d *= scale
                    for i in range(m):
                        jmat[i, j] -= G[i, k] * d
        if full:
            dense_solve(jmat, step, 0, m)
        else:
            for blk in range(n_blocks):
                if bounds[blk + 1] > bounds[blk]:
                    dense_solve(jmat, step, bounds[blk], bounds[blk + 1])
        lam = 1.0
        for _ in range(12):
            for i in range(m):
                ytry[i] = y[i] + lam * step[i]
            local_forces(ytry, m, sec_n, sec_base, sec_loc, delta_prev, cand_idx, n_cand, wheel_par, dt, static,
                         gap_r, gap_s, gap_size, pad_k, pad_c, c1, gap_dn, gap_vn, loc_of,
                         phi, jac, delta_out, force_out, False)
            r1 = _residual(ytry, ystar, G, scale, phi, m, resid)
            if r1 <= (1.0 - 1e-4 * lam) * r0:
                break
            lam *= 0.5
        for i in range(m):
            y[i] = ytry[i]
        r0 = r1
        if r0 < tol:
            return it
        local_forces(y, m, sec_n, sec_base, sec_loc, delta_prev, cand_idx, n_cand, wheel_par, dt, static,
                     gap_r, gap_s, gap_size, pad_k, pad_c, c1, gap_dn, gap_vn, loc_of,
                     phi, jac, delta_out, force_out)
    return -1


@njit(cache=True, inline="always", fastmath=FMA)
def largest(values, start):
    """max(start, values...) with four running maxima: one waited for the previous comparison at
    every element (the maximum does not depend on the order, so this is exact)."""
    m0 = m1 = m2 = m3 = start
    n = values.size
    i = 0
    while i + 4 <= n:
        m0 = max(m0, values[i])
        m1 = max(m1, values[i + 1])
        m2 = max(m2, values[i + 2])
        m3 = max(m3, values[i + 3])
        i += 4
    while i < n:
        m0 = max(m0, values[i])
        i += 1
    return max(max(m0, m1), max(m2, m3))


@njit(cache=True, _nrt=False, fastmath=FMA)
def add_columns(ustar, cols, slots, forces, n_active, u):
    """u = ustar + sum_k forces[k] cols[slots[k]], four columns a pass over u. Each u[i] still
    gets its terms one by one in the order k = 0, 1, ... (the same roundings as one column a
    pass), with a quarter of the loads and stores of u."""
    n = u.size
    for i in range(n):
        u[i] = ustar[i]
    k = 0
    while k + 4 <= n_active:
        c0, c1, c2, c3 = cols[slots[k]], cols[slots[k + 1]], cols[slots[k + 2]], cols[slots[k + 3]]
        f0, f1, f2, f3 = forces[k], forces[k + 1], forces[k + 2], forces[k + 3]
        for i in range(n):
            u[i] = u[i] + f0 * c0[i] + f1 * c1[i] + f2 * c2[i] + f3 * c3[i]
        k += 4
    while k < n_active:
        c0, f0 = cols[slots[k]], forces[k]
        for i in range(n):
            u[i] += f0 * c0[i]
        k += 1


@njit(cache=True, _nrt=False, fastmath=FMA)
def run_steps(n_steps, step0, solver, model, state, rail, wheels, surface, pads, recording, outputs, stats,
              scratch):
    """Advance up to n_steps, stopping early once the leading wheel reaches x_shift.

    The arguments are tuples, grouped as `Simulation._kernel_args` builds them: solver (HHT
    coefficients, Newton tolerance and iteration limit), model (the constant matrices and
    factors), state (u, v, a, f_nl, updated in place), rail (element length, shear parameter,
    DOF maps), wheels (kinematics and contact data, updated in place), surface (the rail-top
    table), pads (hanging sleepers), recording (what to sample how often), outputs (buffers),
    stats (running statistics, updated in place), scratch (a `Scratch`, from `scratch_buffers`).

    Samples every out_every steps go to out_*; every field_every steps (0: never) the displacement
    of field_dofs and each wheel's (world x, angle, normal force) go to out_field*; every
    probe_every steps (0: never) the probes (probe_u @ u + probe_v @ v + probe_a @ a, CSR triples)
    go to out_probe*. Returns (steps done, samples, field snapshots, probe samples, status)."""
    coef, tol, max_iter = solver
    (kc_ptr, kc_idx, k_val, c_val, lptr, lidx, lval, uptr, uidx, uval, ldiag, pos, cols, col_slot, load) = model
    u, v, a, fnl = state
    h, phi_shear, rail_w, rail_t, sleeper_dofs = rail
    (wheel_x, wheel_theta, wheel_omega, speed, radii, tables, contact_dof, wheel_par, spin_par, sections,
     tread_floor, delta_prev, window_origin, x_shift) = wheels
    surf, surf_origin, surf_dx, surf_max, gap_limit = surface
    gap_r, gap_s, gap_size, pad_k, pad_c = pads
    obs_dofs, out_every, field_dofs, field_every, probe_u, probe_v, probe_a, probe_every, chain_dofs = recording
    (out_t, out_wheel, out_vehicle, out_obs, out_iter, out_field_t, out_field_origin, out_field,
     out_field_wheel, out_probe_t, out_probe) = outputs
    stats_w, stats_g = stats
    n = u.size
    n_w, n_sec = delta_prev.shape
    c0, c1, c2, c3, c4, c5, gamma, alpha, dt = (coef[0], coef[1], coef[2], coef[3], coef[4],
                                                coef[5], coef[6], coef[7], coef[8])
    scale = 1.0 + alpha
    (b, p, q, upred, vpred, ustar, work, loc_of, loc_dofs, sec_n, sec_base, sec_tread, sec_loc, cand, cand_idx,
     n_cand, bounds, g_buf, ystar, y, phi, jac_buf, jmat_buf, resid, ytry, nstep, delta_now, force_now, gap_dn,
     gap_vn, prev_dofs, active_slot, active_force) = scratch
    beta_dt2 = 1.0 / c0
    lu_cost = lval.size + uval.size + 3 * n  # multiply-adds of a solve
    pred_a = dt * dt * 0.5 - beta_dt2
    pred_v = dt * (1.0 - gamma)
    n_prev = 0
    n_out = 0
    n_field = 0
    n_probe = 0
    n_probes = probe_u[0].size - 1
    iter_max_since_out = 0
    lead = 0
    for w in range(n_w):
        if wheel_x[w] > wheel_x[lead]:
            lead = w
    for step in range(n_steps):
        if wheel_x[lead] >= x_shift:
            return step, n_out, n_field, n_probe, STATUS_OK
        gstep = step0 + step + 1
        t_new = gstep * dt
        # Free response (acceleration form: only K and C products, no mass product):
        # K_eff (u* - u~) = F - alpha f_n - K((1+alpha) u~ - alpha u_n) - C((1+alpha) v~ - alpha v_n)
        for i in range(n):
            ut = u[i] + dt * v[i] + pred_a * a[i]
            vt = v[i] + pred_v * a[i]
            upred[i] = ut
            vpred[i] = vt
            p[i] = scale * ut - alpha * u[i]
            q[i] = scale * vt - alpha * v[i]
        kc_rhs(kc_ptr, kc_idx, k_val, c_val, p, q, load, fnl, alpha, pos, b)
        lu_solve(lptr, lidx, lval, uptr, uidx, uval, ldiag, pos, b, upred, work, ustar)
        # Kinematics of the wheels at t_{n+1}.
        for w in range(n_w):
            wheel_x[w] += speed[w] * dt
            wheel_theta[w] += wheel_omega[w] * dt
        m = prepare_local(ustar, wheel_x, wheel_theta, window_origin, sections, tread_floor, tables, radii,
                          contact_dof, h, phi_shear, rail_w, rail_t, surf, surf_origin, surf_dx, surf_max,
                          gap_limit, gap_r, gap_s, loc_of, loc_dofs, sec_n, sec_base, sec_tread,
                          sec_loc, cand, delta_now, cand_idx, n_cand, bounds)
        G = g_buf[:m * m].reshape((m, m))
        jac = jac_buf[:m * m].reshape((m, m))
        jmat = jmat_buf[:m * m].reshape((m, m))
        for i in range(m):
            di = loc_dofs[i]
            ystar[i] = ustar[di]
            for j in range(m):
                G[i, j] = cols[col_slot[loc_dofs[j]], di]
        # Newton starts from the previous step's local forces on the DOFs still in the set (fnl):
        # at dt 1e-5 one iteration a step instead of two, the answer the same to the tolerance.
        for i in range(m):
            acc = ystar[i]
            for j in range(m):
                acc += scale * G[i, j] * fnl[loc_dofs[j]]
            y[i] = acc
        for g in range(gap_r.size):
            if gap_r[g] >= 0:
                gap_dn[g] = u[gap_r[g]] - u[gap_s[g]]
                gap_vn[g] = c4 * (v[gap_r[g]] - v[gap_s[g]]) + c5 * (a[gap_r[g]] - a[gap_s[g]])
        iters = newton_local(ystar, G, scale, m, tol, max_iter, sec_n, sec_base, sec_loc, delta_prev,
                             cand_idx, n_cand, wheel_par, dt, False, gap_r, gap_s, gap_size, pad_k, pad_c, c1,
                             gap_dn, gap_vn, loc_of, y, phi, jac, delta_now, force_now, resid, jmat,
                             ytry, nstep, bounds)
        if iters < 0:
            clear_local(m, loc_of, loc_dofs)
            return step, n_out, n_field, n_probe, STATUS_NEWTON_FAILED
        iter_max_since_out = max(iter_max_since_out, iters)
        stats_g[G_NEWTON_TOTAL] += iters
        stats_g[G_NEWTON_MAX] = max(stats_g[G_NEWTON_MAX], iters)
        # Full state at t_{n+1}: add the local forces' response, by the precomputed columns of
        # K_eff^-1 when few DOFs carry force, else by a second solve (cheaper for many wheels).
        n_active = 0
        for j in range(m):
            if phi[j] != 0.0:
                active_slot[n_active] = col_slot[loc_dofs[j]]
                active_force[n_active] = scale * phi[j]
                n_active += 1
        if n_active * n <= lu_cost:
            add_columns(ustar, cols, active_slot, active_force, n_active, u)
        else:
            for j in range(m):
                b[pos[loc_dofs[j]]] += scale * phi[j]
            lu_solve(lptr, lidx, lval, uptr, uidx, uval, ldiag, pos, b, upred, work, u)
        for i in range(n):
            a[i] = c0 * (u[i] - upred[i])
            v[i] = vpred[i] + gamma * dt * a[i]
        for j in range(n_prev):
            fnl[prev_dofs[j]] = 0.0
        for j in range(m):
            fnl[loc_dofs[j]] = phi[j]
            prev_dofs[j] = loc_dofs[j]
        n_prev = m
        clear_local(m, loc_of, loc_dofs)
        # Per-wheel results, wheel spin, statistics.
        for w in range(n_w):
            normal = 0.0
            tread = 0.0
            length = 0
            for i in range(n_sec):
                delta_prev[w, i] = delta_now[w, i]
            pen = largest(delta_now[w], -1.0)
            for c in range(n_cand[w]):
                i = cand_idx[w, c]
                f = force_now[w, i]
                if f > 0.0:
                    normal += f
                    tread += f * sec_tread[w, i]
                    length += 1
            r_c = radii[w] - (tread / normal if normal > 0.0 else 0.0)
            tangential = 0.0
            if normal > 0.0:
                mu, xi_sat, inertia = spin_par[w, 0], spin_par[w, 1], spin_par[w, 2]
                xi = (speed[w] - wheel_omega[w] * r_c) / speed[w]
                ft = -mu * normal * (2.0 / math.pi) * math.atan(xi / xi_sat)
                dft_domega = mu * normal * (2.0 / math.pi) / (1.0 + (xi / xi_sat) ** 2) / xi_sat * r_c / speed[w]
                domega = -dt * r_c * ft / inertia / (1.0 + dt * r_c * dft_domega / inertia)
                wheel_omega[w] += domega
                xi = (speed[w] - wheel_omega[w] * r_c) / speed[w]
                tangential = -mu * normal * (2.0 / math.pi) * math.atan(xi / xi_sat)
            rail_def = rail_field_at(wheel_x[w], h, phi_shear, rail_w, rail_t, u)
            if normal > stats_w[w, S_PEAK_F]:
                stats_w[w, S_PEAK_F] = normal
                stats_w[w, S_PEAK_F_T] = t_new
            stats_w[w, S_SUM_F] += normal
            stats_w[w, S_PEAK_W] = max(stats_w[w, S_PEAK_W], rail_def)
            if normal <= 0.0:
                if stats_w[w, S_LOSS_START] < 0.0:
                    stats_w[w, S_LOSS_START] = t_new - dt
            elif stats_w[w, S_LOSS_START] >= 0.0:
                dur = t_new - dt - stats_w[w, S_LOSS_START]
                stats_w[w, S_LOSS_LONGEST] = max(stats_w[w, S_LOSS_LONGEST], dur)
                stats_w[w, S_LOSS_TOTAL] += dur
                stats_w[w, S_LOSS_START] = -1.0
            if gstep % out_every == 0:
                ow = out_wheel[n_out, w]
                ow[W_NORMAL] = normal
                ow[W_TANGENTIAL] = tangential
                ow[W_PENETRATION] = pen
                ow[W_RAIL_W] = rail_def
                ow[W_RAIL_V] = rail_field_at(wheel_x[w], h, phi_shear, rail_w, rail_t, v)
                ow[W_RAIL_A] = rail_field_at(wheel_x[w], h, phi_shear, rail_w, rail_t, a)
                ow[W_X] = window_origin + wheel_x[w]
                ow[W_THETA] = wheel_theta[w]
                ow[W_OMEGA] = wheel_omega[w]
                ow[W_CONTACT_LENGTH] = length * (sections[1] - sections[0]) if n_sec > 1 else 0.0
                for c in range(chain_dofs.shape[1]):
                    d = chain_dofs[w, c]
                    if d >= 0:
                        out_vehicle[n_out, w, c, 0] = u[d]
                        out_vehicle[n_out, w, c, 1] = v[d]
                        out_vehicle[n_out, w, c, 2] = a[d]
        peak_a = 0.0
        for j in range(sleeper_dofs.size):
            peak_a = max(peak_a, abs(a[sleeper_dofs[j]]))
        if peak_a > stats_g[G_PEAK_SLEEPER_A]:
            stats_g[G_PEAK_SLEEPER_A] = peak_a
            stats_g[G_PEAK_SLEEPER_A_T] = t_new
        if gstep % out_every == 0:
            out_t[n_out] = t_new
            out_iter[n_out] = iter_max_since_out
            iter_max_since_out = 0
            for o in range(obs_dofs.shape[0]):
                for layer in range(4):
                    d = obs_dofs[o, layer]
                    out_obs[n_out, o, layer, 0] = u[d] if d >= 0 else 0.0
                    out_obs[n_out, o, layer, 1] = a[d] if d >= 0 else 0.0
            n_out += 1
        if field_every > 0 and gstep % field_every == 0:
            out_field_t[n_field] = t_new
            out_field_origin[n_field] = window_origin
            for j in range(field_dofs.size):
                out_field[n_field, j] = u[field_dofs[j]]
            for w in range(n_w):
                out_field_wheel[n_field, w, 0] = window_origin + wheel_x[w]
                out_field_wheel[n_field, w, 1] = wheel_theta[w]
                out_field_wheel[n_field, w, 2] = -fnl[contact_dof[w]]
            n_field += 1
        if probe_every > 0 and n_probes > 0 and gstep % probe_every == 0:
            out_probe_t[n_probe] = t_new
            for pr in range(n_probes):
                out_probe[n_probe, pr] = 0.0
            csr_matvec_add(probe_u[0], probe_u[1], probe_u[2], u, out_probe[n_probe], 1.0)
            csr_matvec_add(probe_v[0], probe_v[1], probe_v[2], v, out_probe[n_probe], 1.0)
            csr_matvec_add(probe_a[0], probe_a[1], probe_a[2], a, out_probe[n_probe], 1.0)
            n_probe += 1
    return n_steps, n_out, n_field, n_probe, STATUS_OK


class Scratch(NamedTuple):
    """Work arrays of `run_steps` (its unpacking order), allocated once per simulation.

    The m x m matrices of the local set (G, the Jacobian, the Newton matrix) live in flat buffers
    that run_steps views as m x m each step: with a fixed MAX_LOCAL row stride their few used rows
    fell into the same cache sets."""

    b: np.ndarray  # the free response's right-hand side, in the factor's order (blocklu)
    p: np.ndarray
    q: np.ndarray
    upred: np.ndarray
    vpred: np.ndarray
    ustar: np.ndarray
    work: np.ndarray
    loc_of: np.ndarray  # -1 = not in the local set (clear_local restores it)
    loc_dofs: np.ndarray
    sec_n: np.ndarray
    sec_base: np.ndarray
    sec_tread: np.ndarray
    sec_loc: np.ndarray
    cand: np.ndarray
    cand_idx: np.ndarray
    n_cand: np.ndarray
    bounds: np.ndarray
    g_buf: np.ndarray
    ystar: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    jac_buf: np.ndarray
    jmat_buf: np.ndarray
    resid: np.ndarray
    ytry: np.ndarray
    nstep: np.ndarray
    delta_now: np.ndarray
    force_now: np.ndarray
    gap_dn: np.ndarray
    gap_vn: np.ndarray
    prev_dofs: np.ndarray
    active_slot: np.ndarray  # columns of K_eff^-1 of the DOFs that carry a local force this step
    active_force: np.ndarray


def scratch_buffers(n_dofs: int, factor_size: int, n_wheels: int, n_sections: int, n_gaps: int) -> Scratch:
    """factor_size: `BlockLU.size`, the length of the factor's vectors (b and work)."""
    per_n = {name: np.empty(n_dofs) for name in ("p", "q", "upred", "vpred", "ustar")}
    per_factor = {name: np.zeros(factor_size) for name in ("b", "work")}
    per_local = {name: np.empty(MAX_LOCAL) for name in ("ystar", "y", "phi", "resid", "ytry", "nstep")}
    local_sq = {name: np.empty(MAX_LOCAL * MAX_LOCAL) for name in ("g_buf", "jac_buf", "jmat_buf")}
    sec = (n_wheels, n_sections)
    return Scratch(**per_n, **per_factor, **per_local, **local_sq,
                   loc_of=np.full(n_dofs, -1, dtype=np.int64), loc_dofs=np.empty(MAX_LOCAL, dtype=INDEX),
                   sec_n=np.empty((*sec, 4)), sec_base=np.empty(sec), sec_tread=np.empty(sec),
                   sec_loc=np.empty((*sec, 5), dtype=INDEX), cand=np.zeros(sec, dtype=np.bool_),
                   cand_idx=np.empty(sec, dtype=INDEX), n_cand=np.zeros(n_wheels, dtype=np.int64),
                   bounds=np.zeros(n_wheels + 2, dtype=np.int64), delta_now=np.empty(sec),
                   force_now=np.empty(sec), gap_dn=np.empty(n_gaps), gap_vn=np.empty(n_gaps),
                   prev_dofs=np.empty(MAX_LOCAL, dtype=np.int64), active_slot=np.empty(MAX_LOCAL, dtype=INDEX),
                   active_force=np.empty(MAX_LOCAL))
