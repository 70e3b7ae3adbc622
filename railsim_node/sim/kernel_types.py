"""The argument groups of the compiled kernels (`integrator.run_steps` and `local_set`).

Each group is a NamedTuple, which numba compiles as a typed record: a kernel reads
`wheels.speed_m_s[w]`, not the eleventh positional array. `Simulation` builds them by keyword
(`Model(kc=..., ...)`, `Simulation._wheels`, `scratch_buffers`), never by position.
Arrays marked "in place" are state the kernels update.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .blocklu import BlockLU
from .jit import INDEX


class Csr(NamedTuple):
    indptr: np.ndarray  # INDEX
    indices: np.ndarray  # INDEX
    data: np.ndarray


class Solver(NamedTuple):
    coef: np.ndarray  # integrator.hht_coefficients
    newton_tol_m: float
    newton_max_iter: int


class SharedPattern(NamedTuple):
    """K and C on one sparsity pattern (their union), so that one pass forms K p + C q."""

    indptr: np.ndarray  # INDEX
    indices: np.ndarray  # INDEX
    k_val: np.ndarray
    c_val: np.ndarray


class Model(NamedTuple):
    """The constant matrices of the window and the factor of K_eff."""

    kc: SharedPattern
    factor: BlockLU
    cols: np.ndarray  # (slots, DOFs): columns of K_eff^-1 of every DOF a local force can act on
    col_slot: np.ndarray  # per DOF: its row of `cols` (-1: none)
    load_n: np.ndarray  # the constant load F (updated in place when the window moves)


class State(NamedTuple):
    """u, v, a and the previous step's local forces f_nl, in place."""

    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    fnl: np.ndarray


class Rail(NamedTuple):
    element_m: float
    shear_parameter: float  # phi of the shape functions (0: Euler-Bernoulli)
    w_dof: np.ndarray  # per rail node (-1: interior of a reduced bay)
    theta_dof: np.ndarray
    sleeper_dof: np.ndarray


class Wheels(NamedTuple):
    """Kinematics (x, theta, omega, delta_prev in place) and the contact data of every wheel."""

    x_m: np.ndarray  # window coordinates
    theta_rad: np.ndarray
    omega_rad_s: np.ndarray
    speed_m_s: np.ndarray
    radius_m: np.ndarray
    tables: np.ndarray  # (wheels, TABLE_SIZE + 1): the tread radius deviation (wheel.WheelProfile)
    contact_dof: np.ndarray
    winkler_ds: np.ndarray  # c_w ds of a section [N/m]
    damping_s_m: np.ndarray  # D of contact.section_force and contact.point_force
    point_model: bool  # contact.model point: one Hertz spring at the lowest point (sections_m = [0])
    rail_at_lowest_point: bool  # contact.sections_rail lowest_point: every section reads the rail there
    hertz_n_m1p5: np.ndarray  # K_H of contact.point_force
    centre_drop_m: np.ndarray  # (wheels, TABLE_SIZE + 1): wheel.centre_trajectory's drop (point model)
    pivot_offset_m: np.ndarray  # (wheels, TABLE_SIZE + 1): and the lowest point's offset (both switches)
    friction: np.ndarray  # mu
    creep_saturation: np.ndarray  # xi_sat
    spin_inertia_kg_m2: np.ndarray
    sections_m: np.ndarray  # offsets of the sections from the wheel centre (point model: [0])
    tread_floor_m: np.ndarray  # (wheels, sections): lower bound of the tread height
    delta_prev: np.ndarray  # (wheels, sections): the previous step's penetrations
    window_origin_m: float
    x_shift_m: float  # the leading wheel's window x at which the window must move (run_steps stops)
    candidate_gap_m: float  # sections closer to contact than this enter Newton


class Surface(NamedTuple):
    """The rail-top height table (irregularity.SurfaceTable)."""

    values_m: np.ndarray
    origin_m: float
    spacing_m: float
    max_m: float


class Pads(NamedTuple):
    """The hanging sleepers' pads: DOFs (-1: outside the window), gaps, the pad's law."""

    rail_dof: np.ndarray
    sleeper_dof: np.ndarray
    gap_m: np.ndarray
    stiffness_n_m: float
    damping_n_s_m: float


class Recording(NamedTuple):
    """What the kernel samples and how often (every `*_every` steps; 0: never)."""

    obs_dofs: np.ndarray  # (observed sleepers, 4): sleeper and soil DOFs (-1: outside)
    out_every: int
    field_dofs: np.ndarray
    field_every: int
    probe_u: Csr  # probes = probe_u @ u + probe_v @ v + probe_a @ a
    probe_v: Csr
    probe_a: Csr
    probe_every: int
    chain_dofs: np.ndarray  # (wheels, CHAIN_MAX)


class Outputs(NamedTuple):
    """Buffers the samples go to (views from the first free row)."""

    t: np.ndarray
    wheel: np.ndarray  # (k, wheels, W_FIELDS)
    vehicle: np.ndarray  # (k, wheels, CHAIN_MAX, 3)
    obs: np.ndarray  # (k, observed, 4, 2)
    iters: np.ndarray
    field_t: np.ndarray
    field_origin: np.ndarray
    field: np.ndarray
    field_wheel: np.ndarray  # (k, wheels, 3)
    probe_t: np.ndarray
    probe: np.ndarray

    def after(self, samples: int, fields: int, probes: int) -> "Outputs":
        """The buffers from the first free row of each kind (samples, field snapshots, probes)."""
        start = {"field_t": fields, "field_origin": fields, "field": fields, "field_wheel": fields,
                 "probe_t": probes, "probe": probes}
        return Outputs(*(a[start.get(name, samples):] for name, a in zip(self._fields, self)))


class Stats(NamedTuple):
    per_wheel: np.ndarray  # (wheels, S_WHEEL_FIELDS), in place
    overall: np.ndarray  # (G_FIELDS,), in place


class ForceLaw(NamedTuple):
    """What the local forces depend on besides the local displacements: each wheel's section law,
    the previous penetrations, the pads and their motion at the start of the step."""

    winkler_ds: np.ndarray
    damping_s_m: np.ndarray
    point_model: bool
    hertz_n_m1p5: np.ndarray
    delta_prev: np.ndarray
    dt_s: float
    static: bool  # no rate terms (the static equilibrium)
    pads: Pads
    c1: float  # Newmark's d v / d u
    pad_dn: np.ndarray  # the pads' stretch at the start of the step
    pad_vn: np.ndarray  # its Newmark velocity terms (c4 dv + c5 da)


class LocalSet(NamedTuple):
    """The contact geometry of the step and its local DOF set (built by `local_set.prepare`)."""

    loc_of: np.ndarray  # per DOF: its index in the set, -1 if not in it
    loc_dofs: np.ndarray  # (capacity,)
    sec_n: np.ndarray  # (wheels, sections, 4): shape functions at each section
    sec_base: np.ndarray  # (wheels, sections): surface height minus tread height
    sec_tread: np.ndarray  # (wheels, sections)
    sec_loc: np.ndarray  # (wheels, sections, 5): local indices of contact DOF and element DOFs
    cand: np.ndarray  # (wheels, sections): in Newton
    cand_idx: np.ndarray  # (wheels, sections): cand_idx[w, :n_cand[w]] the candidates
    n_cand: np.ndarray
    bounds: np.ndarray  # (wheels + 2,): wheel w's DOFs are bounds[w]..bounds[w + 1], then the pads'
    delta: np.ndarray  # (wheels, sections): penetration
    force: np.ndarray  # (wheels, sections): normal force


class NewtonWork(NamedTuple):
    """Vectors of the local Newton iteration (capacity long) and the flat m x m buffers that the
    kernel views as m x m matrices each step (G, the Jacobian, the Newton matrix)."""

    ystar: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    resid: np.ndarray
    ytry: np.ndarray
    step: np.ndarray
    g_buf: np.ndarray
    jac_buf: np.ndarray
    jmat_buf: np.ndarray


class StepWork(NamedTuple):
    b: np.ndarray  # the free response's right-hand side, in the factor's order (blocklu)
    p: np.ndarray
    q: np.ndarray
    upred: np.ndarray
    vpred: np.ndarray
    ustar: np.ndarray
    work: np.ndarray
    pad_dn: np.ndarray
    pad_vn: np.ndarray
    active_slot: np.ndarray  # columns of K_eff^-1 of the DOFs that carry a local force this step
    active_force: np.ndarray


class Replay(NamedTuple):
    """A second, linear state of the same window driven only by the rail forces of some wheels
    (`Simulation(probe_wheels=...)`): the track's response to those wheels, which the probes read
    instead of the whole state. The vehicle DOFs carry no load in it (they stay at rest: K, C and M
    do not couple them to the track). `on` False: not stepped (its arrays are empty)."""

    on: bool
    wheel_mask: np.ndarray  # bool per wheel: its rail forces drive the state
    model: Model  # the window's matrices and factor with no constant load
    state: State  # in place
    phi: np.ndarray  # (capacity,): the local forces of the step that drive it
    work: StepWork


class Scratch(NamedTuple):
    step: StepWork
    local: LocalSet
    newton: NewtonWork


def local_buffers(n_dofs: int, capacity: int, n_wheels: int, n_sections: int) -> tuple[LocalSet, NewtonWork]:
    """capacity: an upper bound of the local set's size (`Simulation.local_capacity`)."""
    sec = (n_wheels, n_sections)
    local = LocalSet(loc_of=np.full(n_dofs, -1, dtype=np.int64), loc_dofs=np.empty(capacity, dtype=INDEX),
                     sec_n=np.empty((*sec, 4)), sec_base=np.empty(sec), sec_tread=np.empty(sec),
                     sec_loc=np.empty((*sec, 5), dtype=INDEX), cand=np.zeros(sec, dtype=np.bool_),
                     cand_idx=np.empty(sec, dtype=INDEX), n_cand=np.zeros(n_wheels, dtype=np.int64),
                     bounds=np.zeros(n_wheels + 2, dtype=np.int64), delta=np.empty(sec), force=np.empty(sec))
    vectors = {name: np.empty(capacity) for name in ("ystar", "y", "phi", "resid", "ytry", "step")}
    squares = {name: np.empty(capacity * capacity) for name in ("g_buf", "jac_buf", "jmat_buf")}
    return local, NewtonWork(**vectors, **squares)


def scratch_buffers(n_dofs: int, factor_size: int, capacity: int, n_wheels: int, n_sections: int,
                    n_gaps: int) -> Scratch:
    """Work arrays of `run_steps`, allocated once per simulation. factor_size: `BlockLU.size`."""
    local, newton = local_buffers(n_dofs, capacity, n_wheels, n_sections)
    return Scratch(step_buffers(n_dofs, factor_size, capacity, n_gaps), local, newton)


def step_buffers(n_dofs: int, factor_size: int, capacity: int, n_gaps: int) -> StepWork:
    return StepWork(**{name: np.empty(n_dofs) for name in ("p", "q", "upred", "vpred", "ustar")},
                    b=np.zeros(factor_size), work=np.zeros(factor_size), pad_dn=np.empty(n_gaps),
                    pad_vn=np.empty(n_gaps), active_slot=np.empty(capacity, dtype=INDEX), active_force=np.empty(capacity))
