# fish_twin physical parameters, SI units throughout (m, kg, kg m^2, Pa, N m, W).
# Calibrated by fish-twin calibrate on 2026-12-13T20:09:26+00:00 from config/start/fish_model_md8.yaml
# against targets config/targets/paper_targets.yaml and bags none: cost 2.38049 -> 2.1806.
# Fitted: transmission.eccentric_ratio, transmission.reel_ratio, aes_link.added_mass_coefficient,
# aes_link.normal_drag_area, fin_link.mass, fin_link.added_mass_coefficient, fin_link.com_distance,
# fin_link.inertia, fin_link.normal_drag_area, fin_link.tangential_drag_area.
# Not identifiable: aes_link.added_mass_coefficient (1σ = 1.6× the value), aes_link.normal_drag_area
# (at lower bound; negligible sensitivity; 1σ = 3.2e+06× the value), fin_link.mass (1σ = 25× the
# value), fin_link.added_mass_coefficient (1σ = 26× the value), fin_link.com_distance (1σ = 1.5× the
# value), fin_link.inertia (1σ = 17× the value), fin_link.normal_drag_area (1σ = 3.3× the value),
# fin_link.tangential_drag_area (at lower bound; negligible sensitivity; 1σ = 9e+06× the value).
# Everything else is the start file's. Provenance below; every key is required.
provenance:
  source: "fish-twin calibrate"
  date: "2026-12-13T20:09:26+00:00"
  start_parameters: "config/start/fish_model_md8.yaml"
  hydrodynamics: "morison"
  targets: "config/targets/paper_targets.yaml"
  bags: "none"
  cost_start: "2.38049"
  cost: "2.1806"
  free: "transmission.eccentric_ratio=0.02:0.95, transmission.reel_ratio=0.5:40:log, aes_link.added_mass_coefficient=1:300:log, aes_link.normal_drag_area=1e-07:0.001:log, fin_link.mass=0.001:0.2:log, fin_link.added_mass_coefficient=0.1:200:log, fin_link.com_distance=0.005:0.12:log, fin_link.inertia=1e-08:0.001:log, fin_link.normal_drag_area=1e-05:0.05:log, fin_link.tangential_drag_area=1e-08:0.001:log"
  fitted: "transmission.eccentric_ratio, transmission.reel_ratio, aes_link.added_mass_coefficient, aes_link.normal_drag_area, fin_link.mass, fin_link.added_mass_coefficient, fin_link.com_distance, fin_link.inertia, fin_link.normal_drag_area, fin_link.tangential_drag_area"
  not_identifiable: "aes_link.added_mass_coefficient (1σ = 1.6× the value), aes_link.normal_drag_area (at lower bound; negligible sensitivity; 1σ = 3.2e+06× the value), fin_link.mass (1σ = 25× the value), fin_link.added_mass_coefficient (1σ = 26× the value), fin_link.com_distance (1σ = 1.5× the value), fin_link.inertia (1σ = 17× the value), fin_link.normal_drag_area (1σ = 3.3× the value), fin_link.tangential_drag_area (at lower bound; negligible sensitivity; 1σ = 9e+06× the value)"
  starts: "3"

model:
  model_convention: paper        # paper | energy_consistent (MODEL.md §4, M10-M11)
  chord_length: constant         # constant | arc (M3)
  hydrodynamics: morison         # morison | morison_reactive (MODEL.md §9)

spine:
  youngs_modulus: 1.97e+11       # E [Pa], spring steel
  aes_length: 0.083              # l_T1 [m]
  aes_width: 0.028               # w_T1 [m]
  aes_thickness: 0.4e-3          # d_T1 [m], the installed active elastic spine
  pes_length: 0.020              # l_T2 [m]
  pes_width: 0.025               # w_T2 [m]
  pes_thickness: 0.8e-3          # d_T2 [m], the installed passive elastic spine
  buckling_length_factor: 2.0    # mu [-], Euler buckling length factor (M18)
  stock_thickness_step: 0.1e-3   # [m], spring-steel stock resolution (M19)

transmission:
  eccentric_ratio: 0.630451230137414  # a = d1/d2 [-] calibrated (start 0.5821)
  reel_ratio: 0.9311748925131743  # g = R_D/r_w [-] calibrated (start 1.02119)
  reel_inertia: 5.49e-6          # J_R [kg m^2]
  slide_inertia: 2.03e-6         # J_S [kg m^2]
  pendulum_inertia: 4.61e-5      # J_P [kg m^2]

motor:
  torque_max: 3.0                # T_m,max [N m] (M17)
  power_allowable: 147.34        # P_allow [W] (M20)

fluid:
  density: 1000.0                # rho [kg/m^3]

aes_link:                        # link 1: the AES chord
  mass: 0.03                     # m1 [kg]
  added_mass_coefficient: 68.73079990071794  # c_m,1 [-] calibrated (start 32.33)
  com_distance: 0.0415           # l_c1 [m] from the tail base O
  inertia: 1.72225e-5            # I1 [kg m^2] about the centre of mass
  normal_drag_area: 1.0000342359210419e-07  # c_d,1 S_y,1 [m^2] calibrated (start 1.007e-5)
  tangential_drag_area: 0.0      # c_f,1 S_x,1 [m^2]

fin_link:                        # link 2: PES + rigid caudal fin
  mass: 0.012058210491017287  # m2 [kg] calibrated (start 0.028219)
  added_mass_coefficient: 7.815749811449047  # c_m,2 [-] calibrated (start 3.8891)
  com_distance: 0.04576101424165521  # l_c2 [m] from the hinge O2 calibrated (start 0.044594)
  inertia: 4.63287213874247e-05  # I2 [kg m^2] calibrated (start 3.5e-7)
  normal_drag_area: 0.0038826155388492823  # c_d,2 S_y,2 [m^2] calibrated (start 3.8535e-3)
  tangential_drag_area: 1.0000000406267988e-08  # c_f,2 S_x,2 [m^2] calibrated (start 1.0e-6)

reactive:                        # used only with hydrodynamics: morison_reactive (MODEL.md §9)
  gauss_points: 4                # n, Gauss-Legendre strip points on the fin
  fin_length: 0.12               # l2f [m], hinge to trailing edge
  trailing_edge_added_mass: 0.21328  # m_TE [kg/m]
