# fish_twin physical parameters, SI units throughout (m, kg, kg m^2, Pa, N m, W).
# Calibrated by fish-twin calibrate on 2026-12-13T20:14:11+00:00 from config/start/fish_model_md9.yaml
# against targets config/targets/paper_targets.yaml and bags none: cost 1.11517 -> 1.03854.
# Fitted: transmission.eccentric_ratio, transmission.reel_ratio, aes_link.added_mass_coefficient,
# aes_link.normal_drag_area, fin_link.mass, fin_link.added_mass_coefficient, fin_link.com_distance,
# fin_link.inertia, fin_link.normal_drag_area, fin_link.tangential_drag_area,
# reactive.trailing_edge_added_mass, reactive.fin_length.
# Not identifiable: transmission.eccentric_ratio (1σ = 89× the value; correlated with
# transmission.reel_ratio (singular value 1.0e-04 of the largest)), transmission.reel_ratio (1σ = 89×
# the value; correlated with transmission.eccentric_ratio (singular value 1.0e-04 of the largest)),
# aes_link.added_mass_coefficient (1σ = 1.3× the value), aes_link.normal_drag_area (at lower bound;
# negligible sensitivity; 1σ = 2e+06× the value), fin_link.mass (at lower bound; 1σ = 1.8× the value;
# correlated with fin_link.added_mass_coefficient (singular value 2.5e-04 of the largest)),
# fin_link.added_mass_coefficient (correlated with fin_link.mass (singular value 2.5e-04 of the
# largest)), fin_link.com_distance (1σ = 2.5× the value), fin_link.inertia (1σ = 9.5× the value),
# fin_link.normal_drag_area (1σ = 5.9× the value), fin_link.tangential_drag_area (at lower bound;
# negligible sensitivity; 1σ = 1.2e+07× the value), reactive.trailing_edge_added_mass (1σ = 3.9× the
# value), reactive.fin_length (at upper bound; 1σ = 2.3× the value).
# Everything else is the start file's. Provenance below; every key is required.
provenance:
  source: "fish-twin calibrate"
  date: "2026-12-13T20:14:11+00:00"
  start_parameters: "config/start/fish_model_md9.yaml"
  hydrodynamics: "morison_reactive"
  targets: "config/targets/paper_targets.yaml"
  bags: "none"
  cost_start: "1.11517"
  cost: "1.03854"
  free: "transmission.eccentric_ratio=0.02:0.95, transmission.reel_ratio=0.5:40:log, aes_link.added_mass_coefficient=1:300:log, aes_link.normal_drag_area=1e-07:0.001:log, fin_link.mass=0.003:0.1:log, fin_link.added_mass_coefficient=0.1:200:log, fin_link.com_distance=0.005:0.12:log, fin_link.inertia=1e-08:0.001:log, fin_link.normal_drag_area=1e-05:0.05:log, fin_link.tangential_drag_area=1e-08:0.001:log, reactive.trailing_edge_added_mass=0.001:5:log, reactive.fin_length=0.06:0.15:log"
  fitted: "transmission.eccentric_ratio, transmission.reel_ratio, aes_link.added_mass_coefficient, aes_link.normal_drag_area, fin_link.mass, fin_link.added_mass_coefficient, fin_link.com_distance, fin_link.inertia, fin_link.normal_drag_area, fin_link.tangential_drag_area, reactive.trailing_edge_added_mass, reactive.fin_length"
  not_identifiable: "transmission.eccentric_ratio (1σ = 89× the value; correlated with transmission.reel_ratio (singular value 1.0e-04 of the largest)), transmission.reel_ratio (1σ = 89× the value; correlated with transmission.eccentric_ratio (singular value 1.0e-04 of the largest)), aes_link.added_mass_coefficient (1σ = 1.3× the value), aes_link.normal_drag_area (at lower bound; negligible sensitivity; 1σ = 2e+06× the value), fin_link.mass (at lower bound; 1σ = 1.8× the value; correlated with fin_link.added_mass_coefficient (singular value 2.5e-04 of the largest)), fin_link.added_mass_coefficient (correlated with fin_link.mass (singular value 2.5e-04 of the largest)), fin_link.com_distance (1σ = 2.5× the value), fin_link.inertia (1σ = 9.5× the value), fin_link.normal_drag_area (1σ = 5.9× the value), fin_link.tangential_drag_area (at lower bound; negligible sensitivity; 1σ = 1.2e+07× the value), reactive.trailing_edge_added_mass (1σ = 3.9× the value), reactive.fin_length (at upper bound; 1σ = 2.3× the value)"
  starts: "2"

model:
  model_convention: paper        # paper | energy_consistent (MODEL.md §4, M10-M11)
  chord_length: constant         # constant | arc (M3)
  hydrodynamics: morison_reactive # morison | morison_reactive (MODEL.md §9)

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
  eccentric_ratio: 0.044668044840430576  # a = d1/d2 [-] calibrated (start 0.05)
  reel_ratio: 14.317965738359087  # g = R_D/r_w [-] calibrated (start 12.779069)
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
  added_mass_coefficient: 36.09773359864872  # c_m,1 [-] calibrated (start 32.332)
  com_distance: 0.0415           # l_c1 [m] from the tail base O
  inertia: 1.72225e-5            # I1 [kg m^2] about the centre of mass
  normal_drag_area: 1.0015354389593234e-07  # c_d,1 S_y,1 [m^2] calibrated (start 1.0e-5)
  tangential_drag_area: 0.0      # c_f,1 S_x,1 [m^2]

fin_link:                        # link 2: PES + rigid caudal fin
  mass: 0.0030003829300281307  # m2 [kg] calibrated (start 5.5469e-3)
  added_mass_coefficient: 58.21989829587588  # c_m,2 [-] calibrated (start 37.191)
  com_distance: 0.034063119019042055  # l_c2 [m] from the hinge O2 calibrated (start 0.028190)
  inertia: 7.855547773110834e-05  # I2 [kg m^2] calibrated (start 1.0707e-4)
  normal_drag_area: 0.0007635087327785947  # c_d,2 S_y,2 [m^2] calibrated (start 1.25655e-3)
  tangential_drag_area: 1.000018572855458e-08  # c_f,2 S_x,2 [m^2] calibrated (start 1.0e-6)

reactive:                        # MODEL.md §9
  gauss_points: 4                # n, Gauss-Legendre strip points on the fin
  fin_length: 0.1499999996833639  # l2f [m], hinge to trailing edge calibrated (start 0.12)
  trailing_edge_added_mass: 0.1495995707719653  # m_TE [kg/m] calibrated (start 0.21328)
