# fish_twin physical parameters, SI units throughout (m, kg, kg m^2, Pa, N m, W).
# Calibrated by fish-twin calibrate on 2026-12-16T18:58:55+00:00 from config/start/fish_model_md8.yaml
# against targets config/targets/paper_targets.yaml and bags none: cost 2.38049 -> 2.38049.
# Fitted: none.
# Kept at prior: transmission.eccentric_ratio, transmission.reel_ratio,
# aes_link.added_mass_coefficient, aes_link.normal_drag_area, fin_link.mass,
# fin_link.added_mass_coefficient, fin_link.com_distance, fin_link.inertia, fin_link.normal_drag_area,
# fin_link.tangential_drag_area.
# Not identifiable (by the data alone): aes_link.added_mass_coefficient (1σ = 3.2× the value),
# aes_link.normal_drag_area (negligible sensitivity; 1σ = 3.6e+04× the value), fin_link.mass (1σ = 10×
# the value), fin_link.added_mass_coefficient (1σ = 11× the value), fin_link.com_distance (1σ = 1.9×
# the value), fin_link.inertia (negligible sensitivity; 1σ = 2.9e+03× the value),
# fin_link.normal_drag_area (1σ = 4.2× the value), fin_link.tangential_drag_area (negligible
# sensitivity; 1σ = 1.1e+05× the value).
# Everything else is the start file's. Provenance below; every key is required.
provenance:
  source: "fish-twin calibrate"
  date: "2026-12-16T18:58:55+00:00"
  start_parameters: "config/start/fish_model_md8.yaml"
  hydrodynamics: "morison"
  targets: "config/targets/paper_targets.yaml"
  bags: "none"
  cost_start: "2.38049"
  cost: "2.38049"
  free: "transmission.eccentric_ratio=0.02:0.95, transmission.reel_ratio=0.5:40:log, aes_link.added_mass_coefficient=1:300:log, aes_link.normal_drag_area=1e-07:0.001:log, fin_link.mass=0.001:0.2:log, fin_link.added_mass_coefficient=0.1:200:log, fin_link.com_distance=0.005:0.12:log, fin_link.inertia=1e-08:0.001:log, fin_link.normal_drag_area=1e-05:0.05:log, fin_link.tangential_drag_area=1e-08:0.001:log"
  fitted: "none"
  not_identifiable: "aes_link.added_mass_coefficient (1σ = 3.2× the value), aes_link.normal_drag_area (negligible sensitivity; 1σ = 3.6e+04× the value), fin_link.mass (1σ = 10× the value), fin_link.added_mass_coefficient (1σ = 11× the value), fin_link.com_distance (1σ = 1.9× the value), fin_link.inertia (negligible sensitivity; 1σ = 2.9e+03× the value), fin_link.normal_drag_area (1σ = 4.2× the value), fin_link.tangential_drag_area (negligible sensitivity; 1σ = 1.1e+05× the value)"
  starts: "1"
  prior: "transmission.eccentric_ratio~normal(0.5821, 0.15), transmission.reel_ratio~lognormal(1.02119, 0.7), aes_link.added_mass_coefficient~lognormal(32.33, 0.7), aes_link.normal_drag_area~lognormal(1.007e-05, 0.7), fin_link.mass~lognormal(0.028219, 0.7), fin_link.added_mass_coefficient~lognormal(3.8891, 0.7), fin_link.com_distance~lognormal(0.044594, 0.7), fin_link.inertia~lognormal(3.5e-07, 0.7), fin_link.normal_drag_area~lognormal(0.0038535, 0.7), fin_link.tangential_drag_area~lognormal(1e-06, 0.7)"
  prior_strength: "inf"
  kept_at_prior: "transmission.eccentric_ratio, transmission.reel_ratio, aes_link.added_mass_coefficient, aes_link.normal_drag_area, fin_link.mass, fin_link.added_mass_coefficient, fin_link.com_distance, fin_link.inertia, fin_link.normal_drag_area, fin_link.tangential_drag_area"
  data_share: "transmission.eccentric_ratio=0.43, transmission.reel_ratio=0.90, aes_link.added_mass_coefficient=0.45, aes_link.normal_drag_area=0.00, fin_link.mass=0.52, fin_link.added_mass_coefficient=0.41, fin_link.com_distance=0.91, fin_link.inertia=0.00, fin_link.normal_drag_area=0.64, fin_link.tangential_drag_area=0.00"
  cross_validation: "{\"scheme\": \"leave one group out\", \"folds\": 6, \"units\": 25, \"start_error\": 0.479507, \"start_worst_group\": \"sweep_kappa2_0.164 (0.584)\", \"strengths\": [0.0, 0.3, 3.0, 30.0, Infinity], \"chosen_strength\": Infinity, \"cv_error\": {\"0\": 0.805235, \"0.3\": 0.589063, \"3\": 0.534563, \"30\": 0.496839, \"inf\": 0.479507}, \"train_error\": {\"0\": 0.436845, \"0.3\": 0.454057, \"3\": 0.471005, \"30\": 0.476691, \"inf\": 0.479507}, \"worst_group\": \"sweep_kappa2_0.164 (0.584)\", \"held_out_errors\": {\"P_mean_4_131\": 0.604345, \"amp_ths_4_131\": 0.4638, \"amp_th1_4_131\": -0.008671, \"amp_th2_4_131\": 0.289999, \"thrust_4_131\": -1.011795, \"Eaes_max_4\": -0.147776, \"ths_min_016\": -0.28489, \"ths_max_016\": 0.867603, \"phs_max_016\": 0.437011, \"ths_min_1051\": -0.417602, \"ths_max_1051\": -0.058763, \"phs_max_1051\": -0.669618, \"k1max\": 0.028498, \"k1min_min\": -0.187596, \"k1min_max\": 0.216126, \"k1s_4_257\": 0.096069, \"tauJ_4_257\": 0.370733, \"k1s_6_1051\": -0.443756, \"tauJ_6_1051\": -0.130271, \"P_mean_6_1051\": 0.253417, \"var_opt_6_1051\": 0.118713, \"eta_6_1051\": 0.826739, \"k1s_range_min\": -0.60133, \"k1s_range_max\": 0.246829, \"tauJ_max_131\": 0.871424}}"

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
  eccentric_ratio: 0.5821  # a = d1/d2 [-] calibrated (start 0.5821)
  reel_ratio: 1.02119  # g = R_D/r_w [-] calibrated (start 1.02119)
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
  added_mass_coefficient: 32.32999999999999  # c_m,1 [-] calibrated (start 32.33)
  com_distance: 0.0415           # l_c1 [m] from the tail base O
  inertia: 1.72225e-5            # I1 [kg m^2] about the centre of mass
  normal_drag_area: 1.007e-05  # c_d,1 S_y,1 [m^2] calibrated (start 1.007e-5)
  tangential_drag_area: 0.0      # c_f,1 S_x,1 [m^2]

fin_link:                        # link 2: PES + rigid caudal fin
  mass: 0.028219000000000008  # m2 [kg] calibrated (start 0.028219)
  added_mass_coefficient: 3.889100000000001  # c_m,2 [-] calibrated (start 3.8891)
  com_distance: 0.04459400000000001  # l_c2 [m] from the hinge O2 calibrated (start 0.044594)
  inertia: 3.4999999999999993e-07  # I2 [kg m^2] calibrated (start 3.5e-7)
  normal_drag_area: 0.0038534999999999954  # c_d,2 S_y,2 [m^2] calibrated (start 3.8535e-3)
  tangential_drag_area: 1.0000000000000004e-06  # c_f,2 S_x,2 [m^2] calibrated (start 1.0e-6)

reactive:                        # used only with hydrodynamics: morison_reactive (MODEL.md §9)
  gauss_points: 4                # n, Gauss-Legendre strip points on the fin
  fin_length: 0.12               # l2f [m], hinge to trailing edge
  trailing_edge_added_mass: 0.21328  # m_TE [kg/m]

# Posterior covariance of the fitted parameters in their fitting scale (ln x for log-scaled ones):
# tune --interval propagates it to κ1*, its stock thickness and f_max.
uncertainty:
  parameters: [transmission.eccentric_ratio, transmission.reel_ratio, aes_link.added_mass_coefficient, aes_link.normal_drag_area, fin_link.mass, fin_link.added_mass_coefficient, fin_link.com_distance, fin_link.inertia,
    fin_link.normal_drag_area, fin_link.tangential_drag_area]
  log: [false, true, true, true, true, true, true, true, true, true]
  covariance:
  - [0.01278564630372951, -0.024972363886704988, 0.007984692523839222, 1.6294272125642165e-06, -0.001156485101911845, 0.0007152843600602873, -0.0026507085161363107, -1.651387125249241e-05, 0.005724947666587054,
    6.781171339332585e-07]
  - [-0.02497236388670498, 0.05043867412491682, -0.015211994039448262, -3.4894252839900544e-06, 0.0014988430823290645, -0.00251439110986906, 0.005118671761818285, 3.467309423678469e-05, -0.014362388101496528,
    -1.3538782660370598e-06]
  - [0.007984692523839201, -0.015211994039448269, 0.2690141928417366, 3.6087221833038756e-06, -0.0339642381363391, 0.0025560440642656635, 0.0008175324302316238, 0.00012888995507074903, 0.01715383331084395,
    1.388242731971121e-07]
  - [1.6294272125642148e-06, -3.4894252839900535e-06, 3.608722183303857e-06, 0.48999999804556704, 1.7865529407924762e-07, -1.312088905397864e-06, -6.672188425662678e-07, 4.009330071390047e-09, -8.171445542962757e-06,
    -4.5289734133184097e-10]
  - [-0.0011564851019118566, 0.0014988430823290816, -0.033964238136339454, 1.7865529407923005e-07, 0.23662688097015214, -0.21579215636498847, -0.039130124008210886, -9.679317368661639e-05, 0.06669315441089518,
    9.453993257592287e-07]
  - [0.0007152843600602964, -0.002514391109869065, 0.0025560440642658417, -1.3120889053978518e-06, -0.21579215636498864, 0.28798731438715747, -0.011487003197295587, -3.4009376497889715e-05, 0.02727549555663247,
    3.7761804810327283e-07]
  - [-0.0026507085161363193, 0.005118671761818301, 0.0008175324302312601, -6.67218842566276e-07, -0.03913012400821075, -0.011487003197295693, 0.04422533156586115, -0.0001658659883116548, -0.08086275504695463,
    -7.31738606531269e-07]
  - [-1.6513871252492307e-05, 3.4673094236784505e-05, 0.0001288899550707496, 4.0093300713900625e-09, -9.679317368661665e-05, -3.400937649788955e-05, -0.0001658659883116547, 0.4899994104725989, 0.0002184389290324037,
    2.374539570318215e-09]
  - [0.0057249476665870635, -0.014362388101496544, 0.017153833310844333, -8.171445542962738e-06, 0.06669315441089498, 0.027275495556632657, -0.08086275504695462, 0.0002184389290324038, 0.17860809608622824,
    2.4728758230026857e-06]
  - [6.781171339332584e-07, -1.3538782660370598e-06, 1.3882427319711186e-07, -4.528973413318409e-10, 9.453993257592272e-07, 3.7761804810327505e-07, -7.317386065312689e-07, 2.3745395703182134e-09, 2.4728758230026852e-06,
    0.48999999965779084]
