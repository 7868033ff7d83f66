# MODEL.md §8 start values (printed model) — the start of config/fish_printed_model.yaml (kept by cross-validation).
# fish_twin physical parameters — SI units throughout (m, kg, kg m^2, Pa, N m, W).
#
# Provenance
# - spine, reel/slide/pendulum inertias, motor limits, density: paper Table 1
#   (Liao et al., arXiv:2406.03875); MODEL.md §8.
# - transmission ratios, link masses, added-mass coefficients, centres of mass,
#   inertias and drag areas: IDENTIFIED by fitting the printed model to the paper's
#   published results (MODEL.md §8, a partial fit). Replace them with your own
#   calibration; every key below is required.
provenance:
  source: "MODEL.md section 8 defaults (paper Table 1 + identified link/hydrodynamic values)"
  identified: "transmission ratios, aes_link, fin_link"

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
  eccentric_ratio: 0.5821        # a = d1/d2 [-] (identified; e.g. d1 = 10 mm, d2 = 17.179 mm)
  reel_ratio: 1.02119            # g = R_D/r_w [-] (identified; beta amplitude g*asin(a) = 0.6345 rad)
  reel_inertia: 5.49e-6          # J_R [kg m^2]
  slide_inertia: 2.03e-6         # J_S [kg m^2]
  pendulum_inertia: 4.61e-5      # J_P [kg m^2]

motor:
  torque_max: 3.0                # T_m,max [N m] (M17)
  power_allowable: 147.34        # P_allow [W] (M20)

fluid:
  density: 1000.0                # rho [kg/m^3]

aes_link:                        # link 1: the AES chord (identified; I1 + M1 lc1^2 = 1.7393e-3 kg m^2)
  mass: 0.03                     # m1 [kg]
  added_mass_coefficient: 32.33  # c_m,1 [-]
  com_distance: 0.0415           # l_c1 [m] from the tail base O
  inertia: 1.72225e-5            # I1 [kg m^2] about the centre of mass
  normal_drag_area: 1.007e-5     # c_d,1 S_y,1 [m^2]
  tangential_drag_area: 0.0      # c_f,1 S_x,1 [m^2]

fin_link:                        # link 2: PES + rigid caudal fin (identified; M2 = 0.13797 kg)
  mass: 0.028219                 # m2 [kg]
  added_mass_coefficient: 3.8891 # c_m,2 [-]
  com_distance: 0.044594         # l_c2 [m] from the hinge O2
  inertia: 3.5e-7                # I2 [kg m^2] (barely identifiable)
  normal_drag_area: 3.8535e-3    # c_d,2 S_y,2 [m^2]
  tangential_drag_area: 1.0e-6   # c_f,2 S_x,2 [m^2]

reactive:                        # used only with hydrodynamics: morison_reactive (MODEL.md §9)
  gauss_points: 4                # n, Gauss-Legendre strip points on the fin
  fin_length: 0.12               # l2f [m], hinge to trailing edge
  trailing_edge_added_mass: 0.21328  # m_TE [kg/m]
