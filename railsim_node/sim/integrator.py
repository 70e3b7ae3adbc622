"""HHT-alpha time stepping of the wheel-track system with Newton-Raphson on the local nonlinearities.

The system M a + C v + K u = F + f_nl(u, v) is linear except for f_nl: the wheel-rail contact
sections and the unilateral pads of hanging sleepers. Both act on a handful of DOFs ("the local
set" I, `local_set`). With HHT-alpha (Hilber, Hughes & Taylor 1977) the effective matrix
    K_eff = c0 M + (1 + alpha) c1 C + (1 + alpha) K
is constant, so it is factorised once, and one step is
    u* = K_eff^-1 b_n                              (one sparse LU solve, the free response)
    y = u*_I + (1 + alpha) G f_nl(y),  G = [K_eff^-1]_II   (Newton on the few local DOFs)
    u_{n+1} = u* + (1 + alpha) sum_j f_nl,j K_eff^-1 e_j  (precomputed columns of K_eff^-1)
which is exactly the monolithic Newton-Raphson solution of the implicit step, at the cost of one
solve (tests/sim/test_reference.py checks it against that solution). A Newton iteration that does
not converge stops the run with a status; it never carries on.

Everything here is numba-compiled; the argument groups are in `kernel_types`, and
`simulation.py` is the Python side.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import local_set
from .blocklu import solve as lu_solve
from .contact import creep_force
from .jit import FMA, INDEX, inline_kernel, kernel
from .kernel_types import ForceLaw
from .rail import shape_values

# Output layout of the per-wheel sample array.
W_NORMAL, W_TANGENTIAL, W_PENETRATION, W_RAIL_W, W_RAIL_V, W_RAIL_A, W_X, W_THETA, W_OMEGA, \
    W_CONTACT_LENGTH, W_FIELDS = range(11)
# Running statistics layout (per wheel, then global).
S_PEAK_F, S_PEAK_F_T, S_SUM_F, S_LOSS_START, S_LOSS_LONGEST, S_PEAK_W, S_LOSS_TOTAL, S_WHEEL_FIELDS = range(8)
G_PEAK_SLEEPER_A, G_PEAK_SLEEPER_A_T, G_NEWTON_TOTAL, G_NEWTON_MAX, G_FIELDS = range(5)

STATUS_OK, STATUS_NEWTON_FAILED = 0, 1


@njit(cache=True, fastmath=FMA)
def hht_coefficients(dt, alpha):
    beta = (1.0 - alpha) ** 2 / 4.0
    gamma = 0.5 - alpha
    return np.array([1.0 / (beta * dt * dt), gamma / (beta * dt), 1.0 / (beta * dt),
                     1.0 / (2.0 * beta) - 1.0, gamma / beta - 1.0, dt * (gamma / (2.0 * beta) - 1.0),
                     gamma, alpha, dt])


@kernel
def csr_matvec_add(a, x, out, scale):
    """out += scale a x for a `Csr` a."""
    for i in range(out.size):
        acc = 0.0
        for k in range(a.indptr[i], a.indptr[i + 1]):
            acc += a.data[k] * x[a.indices[k]]
        out[i] += scale * acc


@kernel
def kc_rhs(kc, p, q, load, fnl, alpha, pos, rhs):
    """rhs[pos[i]] = load_i - alpha fnl_i - (K p + C q)_i: the free response's right-hand side,
    written straight into the factor's order, K and C on one pattern (`SharedPattern`). Even and
    odd entries of a row go to two sums (two independent chains of additions)."""
    one, two = INDEX(1), INDEX(2)
    indptr, indices, k_val, c_val = kc.indptr, kc.indices, kc.k_val, kc.c_val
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


@inline_kernel
def rail_field_at(x, rail, field):
    """Beam field (displacement, velocity or acceleration vector) at window position x."""
    h, rail_w, rail_t = rail.element_m, rail.w_dof, rail.theta_dof
    e = int(math.floor(x / h))
    if e < 0 or e >= rail_w.size - 1:
        return 0.0
    n0, n1, n2, n3 = shape_values(x / h - e, h, rail.shear_parameter)
    return n0 * field[rail_w[e]] + n1 * field[rail_t[e]] + n2 * field[rail_w[e + 1]] + n3 * field[rail_t[e + 1]]


@inline_kernel
def largest(values, start):
    """max(start, values...) with four running maxima (the maximum does not depend on the order,
    so this is exact)."""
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


@kernel
def add_columns(ustar, cols, slots, forces, n_active, u):
    """u = ustar + sum_k forces[k] cols[slots[k]], four columns a pass over u. Each u[i] still
    gets its terms one by one in the order k = 0, 1, ... (the same roundings as one column a
    pass)."""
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


# --- one step, in the order run_steps takes them --------------------------------------------

@inline_kernel
def _free_response(coef, model, state, work):
    """u* = the step's solution without the new local forces (acceleration form: only K and C
    products): K_eff (u* - u~) = F - alpha f_n - K((1+alpha) u~ - alpha u_n) - C((1+alpha) v~ - alpha v_n).
    Leaves the predictors u~, v~ in work.upred, work.vpred and the right-hand side in work.b."""
    u, v, a = state.u, state.v, state.a
    gamma, alpha, dt = coef[6], coef[7], coef[8]
    scale = 1.0 + alpha
    pred_a = dt * dt * 0.5 - 1.0 / coef[0]
    pred_v = dt * (1.0 - gamma)
    for i in range(u.size):
        ut = u[i] + dt * v[i] + pred_a * a[i]
        vt = v[i] + pred_v * a[i]
        work.upred[i] = ut
        work.vpred[i] = vt
        work.p[i] = scale * ut - alpha * u[i]
        work.q[i] = scale * vt - alpha * v[i]
    kc_rhs(model.kc, work.p, work.q, model.load_n, state.fnl, alpha, model.factor.pos, work.b)
    lu_solve(model.factor, work.b, work.upred, work.work, work.ustar)


@inline_kernel
def _local_problem(m, scale, model, state, ustar, local, newton, G):
    """G = [K_eff^-1]_II, y* = u*_I, and Newton's start: the previous step's local forces on the
    DOFs still in the set (state.fnl), y = y* + scale G f_nl."""
    cols, col_slot, loc_dofs = model.cols, model.col_slot, local.loc_dofs
    for i in range(m):
        di = loc_dofs[i]
        newton.ystar[i] = ustar[di]
        for j in range(m):
            G[i, j] = cols[col_slot[loc_dofs[j]], di]
    for i in range(m):
        acc = newton.ystar[i]
        for j in range(m):
            acc += scale * G[i, j] * state.fnl[loc_dofs[j]]
        newton.y[i] = acc


@inline_kernel
def _pad_motion(coef, pads, state, work):
    """Each pad's stretch and Newmark velocity terms at the start of the step."""
    c4, c5 = coef[4], coef[5]
    u, v, a = state.u, state.v, state.a
    for g in range(pads.rail_dof.size):
        r, s = pads.rail_dof[g], pads.sleeper_dof[g]
        if r >= 0:
            work.pad_dn[g] = u[r] - u[s]
            work.pad_vn[g] = c4 * (v[r] - v[s]) + c5 * (a[r] - a[s])


@inline_kernel
def _complete_state(m, scale, coef, model, state, local, phi, work):
    """u_{n+1} = u* + the local forces' response, by the precomputed columns of K_eff^-1 when few
    DOFs carry force, else by a second solve; then a, v, and f_nl: the forces of this step on its
    local set and zero everywhere else. f_nl is the -alpha f_n term of the next step, the
    nonlinear force at t_n, so no entry may outlive the set it was computed on (clearing the whole
    vector needs no memory of the previous set across run_steps calls or window shifts)."""
    u, n = state.u, state.u.size
    factor, loc_dofs = model.factor, local.loc_dofs
    c0, gamma, dt = coef[0], coef[6], coef[8]
    lu_cost = factor.lower_val.size + factor.upper_val.size + 3 * n  # multiply-adds of a solve
    n_active = 0
    for j in range(m):
        if phi[j] != 0.0:
            work.active_slot[n_active] = model.col_slot[loc_dofs[j]]
            work.active_force[n_active] = scale * phi[j]
            n_active += 1
    if n_active * n <= lu_cost:
        add_columns(work.ustar, model.cols, work.active_slot, work.active_force, n_active, u)
    else:
        for j in range(m):
            work.b[factor.pos[loc_dofs[j]]] += scale * phi[j]
        lu_solve(factor, work.b, work.upred, work.work, u)
    for i in range(n):
        state.a[i] = c0 * (u[i] - work.upred[i])
        state.v[i] = work.vpred[i] + gamma * dt * state.a[i]
    state.fnl[:] = 0.0
    for j in range(m):
        state.fnl[loc_dofs[j]] = phi[j]


@inline_kernel
def _replay_step(m, scale, coef, replay, wheels, local, phi):
    """One step of the replay state (`kernel_types.Replay`): the same HHT step as the whole state's,
    with no constant load and, of the step's local forces, only the replayed wheels' rail forces
    (not the vehicle side's force on the contact DOF, not the pads'). Called after the whole
    state's step, before the local set is cleared."""
    for j in range(m):
        replay.phi[j] = 0.0
    for w in range(wheels.x_m.size):
        if replay.wheel_mask[w]:
            for j in range(local.bounds[w], local.bounds[w + 1]):
                if local.loc_dofs[j] != wheels.contact_dof[w]:
                    replay.phi[j] = phi[j]
    _free_response(coef, replay.model, replay.state, replay.work)
    _complete_state(m, scale, coef, replay.model, replay.state, local, replay.phi, replay.work)


@inline_kernel
def _contact_totals(wheels, local, w):
    """Wheel w's normal force, force-weighted tread height and sections in contact."""
    normal = 0.0
    tread = 0.0
    length = 0
    for c in range(local.n_cand[w]):
        i = local.cand_idx[w, c]
        f = local.force[w, i]
        if f > 0.0:
            normal += f
            tread += f * local.sec_tread[w, i]
            length += 1
    return normal, tread, length


@inline_kernel
def _spin(wheels, w, normal, contact_radius, dt):
    """One linearised backward-Euler step of the wheel's spin, J domega/dt = -r_c F_t(omega);
    returns the creep force at the new spin."""
    friction, saturation = wheels.friction[w], wheels.creep_saturation[w]
    inertia, speed = wheels.spin_inertia_kg_m2[w], wheels.speed_m_s[w]
    ft, dft_domega = creep_force(normal, speed, wheels.omega_rad_s[w], contact_radius, friction, saturation)
    domega = -dt * contact_radius * ft / inertia / (1.0 + dt * contact_radius * dft_domega / inertia)
    wheels.omega_rad_s[w] += domega
    return creep_force(normal, speed, wheels.omega_rad_s[w], contact_radius, friction, saturation)[0]


@inline_kernel
def _wheel_stats(stats_w, w, normal, rail_def, t_new, dt):
    """Peak force, mean force, peak rail deflection and contact-loss times of wheel w."""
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


@inline_kernel
def _sample_wheel(ow, vehicle, w, wheels, rail, state, recording, normal, tangential, pen, rail_def, length):
    """One output sample of wheel w: its row of the wheel array and its vehicle chain."""
    x, sections = wheels.x_m[w], wheels.sections_m
    ow[W_NORMAL] = normal
    ow[W_TANGENTIAL] = tangential
    ow[W_PENETRATION] = pen
    ow[W_RAIL_W] = rail_def
    ow[W_RAIL_V] = rail_field_at(x, rail, state.v)
    ow[W_RAIL_A] = rail_field_at(x, rail, state.a)
    ow[W_X] = wheels.window_origin_m + x
    ow[W_THETA] = wheels.theta_rad[w]
    ow[W_OMEGA] = wheels.omega_rad_s[w]
    ow[W_CONTACT_LENGTH] = length * (sections[1] - sections[0]) if sections.size > 1 else 0.0
    for c in range(recording.chain_dofs.shape[1]):
        d = recording.chain_dofs[w, c]
        if d >= 0:
            vehicle[w, c, 0] = state.u[d]
            vehicle[w, c, 1] = state.v[d]
            vehicle[w, c, 2] = state.a[d]


@inline_kernel
def _wheels_after_step(wheels, rail, state, local, recording, outputs, stats_w, n_out, sample, t_new, dt):
    """Per-wheel results of the step: penetrations kept for the next rate, spin, statistics and,
    if `sample`, the output row n_out."""
    for w in range(wheels.x_m.size):
        for i in range(wheels.sections_m.size):
            wheels.delta_prev[w, i] = local.delta[w, i]
        pen = largest(local.delta[w], -1.0)
        normal, tread, length = _contact_totals(wheels, local, w)
        contact_radius = wheels.radius_m[w] - (tread / normal if normal > 0.0 else 0.0)
        tangential = 0.0
        if normal > 0.0:
            tangential = _spin(wheels, w, normal, contact_radius, dt)
        rail_def = rail_field_at(wheels.x_m[w], rail, state.u)
        _wheel_stats(stats_w, w, normal, rail_def, t_new, dt)
        if sample:
            _sample_wheel(outputs.wheel[n_out, w], outputs.vehicle[n_out], w, wheels, rail, state, recording,
                          normal, tangential, pen, rail_def, length)


@inline_kernel
def _sample_track(outputs, recording, state, n_out, t_new, iters):
    outputs.t[n_out] = t_new
    outputs.iters[n_out] = iters
    obs_dofs = recording.obs_dofs
    for o in range(obs_dofs.shape[0]):
        for layer in range(4):
            d = obs_dofs[o, layer]
            outputs.obs[n_out, o, layer, 0] = state.u[d] if d >= 0 else 0.0
            outputs.obs[n_out, o, layer, 1] = state.a[d] if d >= 0 else 0.0


@inline_kernel
def _sample_field(outputs, recording, state, wheels, n_field, t_new):
    outputs.field_t[n_field] = t_new
    outputs.field_origin[n_field] = wheels.window_origin_m
    for j in range(recording.field_dofs.size):
        outputs.field[n_field, j] = state.u[recording.field_dofs[j]]
    for w in range(wheels.x_m.size):
        outputs.field_wheel[n_field, w, 0] = wheels.window_origin_m + wheels.x_m[w]
        outputs.field_wheel[n_field, w, 1] = wheels.theta_rad[w]
        outputs.field_wheel[n_field, w, 2] = -state.fnl[wheels.contact_dof[w]]


@inline_kernel
def _sample_probes(outputs, recording, state, n_probe, t_new):
    outputs.probe_t[n_probe] = t_new
    row = outputs.probe[n_probe]
    for pr in range(row.size):
        row[pr] = 0.0
    csr_matvec_add(recording.probe_u, state.u, row, 1.0)
    csr_matvec_add(recording.probe_v, state.v, row, 1.0)
    csr_matvec_add(recording.probe_a, state.a, row, 1.0)


@inline_kernel
def _peak_sleeper_acceleration(rail, state, stats_g, t_new):
    peak_a = 0.0
    for j in range(rail.sleeper_dof.size):
        peak_a = max(peak_a, abs(state.a[rail.sleeper_dof[j]]))
    if peak_a > stats_g[G_PEAK_SLEEPER_A]:
        stats_g[G_PEAK_SLEEPER_A] = peak_a
        stats_g[G_PEAK_SLEEPER_A_T] = t_new


@inline_kernel
def _leading_wheel(wheels):
    lead = 0
    for w in range(wheels.x_m.size):
        if wheels.x_m[w] > wheels.x_m[lead]:
            lead = w
    return lead


@kernel
def run_steps(n_steps, step0, solver, model, state, rail, wheels, surface, pads, recording, outputs, stats,
              scratch, replay):
    """Advance up to n_steps, stopping early once the leading wheel reaches wheels.x_shift_m.

    The arguments are the groups of `kernel_types` (state, wheels' kinematics, stats and scratch
    updated in place). Samples every recording.out_every steps; every field_every steps (0: never)
    the displacements of field_dofs and each wheel's (world x, angle, normal force); every
    probe_every steps (0: never) the probes, of replay.state when replay.on (stepped alongside).
    Returns (steps done, samples, field snapshots, probe samples, status)."""
    coef = solver.coef
    dt, scale = coef[8], 1.0 + coef[7]
    work, local, newton = scratch.step, scratch.local, scratch.newton
    law = ForceLaw(wheels.winkler_ds, wheels.damping_s_m, wheels.point_model, wheels.hertz_n_m1p5,
                   wheels.delta_prev, dt, False, pads, coef[1], work.pad_dn, work.pad_vn)
    n_probes = recording.probe_u.indptr.size - 1
    n_out, n_field, n_probe, iter_max_since_out = 0, 0, 0, 0
    lead = _leading_wheel(wheels)
    for step in range(n_steps):
        if wheels.x_m[lead] >= wheels.x_shift_m:
            return step, n_out, n_field, n_probe, STATUS_OK
        gstep = step0 + step + 1
        t_new = gstep * dt
        _free_response(coef, model, state, work)
        for w in range(wheels.x_m.size):  # the wheels' kinematics at t_{n+1}
            wheels.x_m[w] += wheels.speed_m_s[w] * dt
            wheels.theta_rad[w] += wheels.omega_rad_s[w] * dt
        m = local_set.prepare(work.ustar, wheels, rail, surface, pads, local)
        G = newton.g_buf[:m * m].reshape((m, m))
        jac = newton.jac_buf[:m * m].reshape((m, m))
        jmat = newton.jmat_buf[:m * m].reshape((m, m))
        _local_problem(m, scale, model, state, work.ustar, local, newton, G)
        _pad_motion(coef, pads, state, work)
        iters = local_set.newton(solver, scale, m, local, law, G, jac, jmat, newton)
        if iters < 0:
            local_set.clear(m, local)
            return step, n_out, n_field, n_probe, STATUS_NEWTON_FAILED
        iter_max_since_out = max(iter_max_since_out, iters)
        stats.overall[G_NEWTON_TOTAL] += iters
        stats.overall[G_NEWTON_MAX] = max(stats.overall[G_NEWTON_MAX], iters)
        _complete_state(m, scale, coef, model, state, local, newton.phi, work)
        if replay.on:
            _replay_step(m, scale, coef, replay, wheels, local, newton.phi)
        local_set.clear(m, local)
        sample = gstep % recording.out_every == 0
        _wheels_after_step(wheels, rail, state, local, recording, outputs, stats.per_wheel, n_out, sample, t_new, dt)
        _peak_sleeper_acceleration(rail, state, stats.overall, t_new)
        if sample:
            _sample_track(outputs, recording, state, n_out, t_new, iter_max_since_out)
            iter_max_since_out = 0
            n_out += 1
        if recording.field_every > 0 and gstep % recording.field_every == 0:
            _sample_field(outputs, recording, state, wheels, n_field, t_new)
            n_field += 1
        if recording.probe_every > 0 and n_probes > 0 and gstep % recording.probe_every == 0:
            _sample_probes(outputs, recording, replay.state if replay.on else state, n_probe, t_new)
            n_probe += 1
    return n_steps, n_out, n_field, n_probe, STATUS_OK
