# The paper's case: Bogdevicius & Zygiene (2014), Tab. 1; 100 km/h, one 100 mm flat, R65 rail.
# SI units throughout. Values the paper leaves open are marked "open:" (see docs/model.md).
name: paper_2014
gravity_m_s2: 9.81
rail:                                   # R65
  youngs_modulus_pa: 206.0e9            # E_R
  poisson_ratio: 0.30                   # nu_R
  density_kg_m3: 7850.0                 # rho_R (rho_R * A_R = 64.9 kg/m; Tab. 1 m_R = 65 kg/m)
  area_m2: 82.65e-4                     # A_R
  second_moment_m4: 3.54e-5             # J_R
  beam_theory: euler_bernoulli          # open: euler_bernoulli | timoshenko
  shear_coefficient: 0.4                # open: Timoshenko shear coefficient for a rail section
  axial_force_n: 0.0                    # F_x
  head_transverse_radius_m: 0.5         # open: R65 crown radius (GOST R 51685)
  initial_shape: []                     # initial (stress-free) vertical shape of the rail
track:
  sleeper_spacing_m: 0.5435             # L_p
  elements_per_bay: 10
  window_sleepers: 40                   # open: length of the moving track window (docs/validation.md)
  reduction: craig_bampton              # open: bays away from the wheel reduced (none = full FE everywhere)
  full_bays: 1                          # full-FE bays on each side of the bays the contact zone reaches
  bay_modes: 2                          # fixed-interface modes kept per reduced bay
  end_layer_bays: 3                     # open: damped rail bays at each window end (absorb the shift's disturbance)
  end_layer_damping_s: 1.0e-5           # open: beta of C = beta K in those bays (zeta = 1 at 32 kHz, 0.03 at 1 kHz)
  sleeper_mass_kg: 265.0                # m_sl
  pad:
    stiffness_n_m: 140.0e6              # k_pad
    damping_n_s_m: 45.0e3               # C_pad
  soil:
    masses_kg: [500.0, 300.0, 200.0]                    # m_s1..m_s3
    stiffness_n_m: [180.0e6, 170.0e6, 160.0e6, 150.0e6] # k_s01, k_s12, k_s23, k_s34
    damping_n_s_m: [90.0e3, 70.0e3, 60.0e3, 50.0e3]     # C_s01, C_s12, C_s23, C_s34
    shear_coupling: true
    shear_stiffness_n_m: [15.0e6, 16.0e6, 17.0e6]       # k_s11, k_s22, k_s33
    shear_damping_n_s_m: [10.0e3, 13.0e3, 15.0e3]       # C_s11, C_s22, C_s33
  gap_sleepers: []                      # e.g. [{sleeper: 4, gap_m: 1.0e-3}]
  irregularities: []                    # e.g. [{type: dip, position_m: 3.0, length_m: 0.3, depth_m: 1.0e-3}]
vehicle:                                # 1/8 of wagon 12-9780
  speed_kmh: 100.0
  car_body_mass_kg: 8743.0              # m_bg4
  bogie_mass_kg: 700.0                  # m_bg3
  wheelset_mass_kg: 640.0               # m_bg2
  contact_mass_kg: 110.7                # open: m_bg1, so the static wheel load is the paper's 100 kN
  secondary_stiffness_n_m: 2.55e6       # k_bg34
  secondary_damping_n_s_m: 10.0e3       # C_bg4
  primary_stiffness_n_m: 6.5e6          # k_bg23
  primary_damping_n_s_m: 100.0e3        # C_bg3
  wheel_stiffness_n_m: 56.0e6           # k_bg12
  wheel_damping_n_s_m: 50.0e3           # C_bg2
  wheel_spin_inertia_kg_m2: 35.0        # open: half the polar inertia of a freight wheelset
  start_position_m: 0.0
wheel:
  radius_m: 0.495                       # R_W
  youngs_modulus_pa: 210.0e9            # E_W
  poisson_ratio: 0.30                   # nu_W
  harmonics: 1024                       # open: Fourier harmonics of R(phi)
  flats:
    - {length_m: 0.1, angle_deg: 0.0, shape: sharp, depth_m: 0.0}
  first_flat_contact_time_s: 0.08302    # the paper's first flat contact
contact:
  model: sections                       # open: sections (1 mm sections over the real tread) | point (one Hertz spring)
  point_geometry: exact                 # point model's wheel-centre trajectory: exact (cut flat) | series (Fourier R(phi))
  sections_rail: own                    # diagnostic: own | lowest_point (all sections read the rail where the point model does)
  hertz_constant_n_m1p5: null           # K_H; null = Hertz for the wheel and rail-head radii (1.07e11)
  restitution: 0.65                     # e
  max_penetration_velocity_m_s: 10.0    # delta_dot_max
  linear_damping_n_s_m: 44.2e3          # C_bg1
  friction_coefficient: 0.3             # mu
  creep_saturation: 2.0e-3              # open: creepage where friction saturates
  section_length_m: 1.0e-3              # open: length of one contact section
solver:
  dt_s: 1.0e-6                          # the paper's step
  duration_s: 0.12
  hht_alpha: -0.05                      # open: numerical damping of the highest modes
  newton_tol_m: 1.0e-11
  newton_max_iter: 30
  initial_state: static                 # open: static (at rest) or rolling (moving with the wheels)
output:
  rate_hz: 10000.0
  field_rate_hz: 2000.0                 # whole-track snapshots (3D view, rail profile topic); 0 = none
  observed_sleepers: []                 # world sleeper numbers; [] = the one nearest the first impact
