# fish_twin physical parameters, SI units throughout (m, kg, kg m^2, Pa, N m, W).
# Calibrated by fish-twin calibrate on 2026-12-16T18:52:46+00:00 from config/start/fish_model_md9.yaml
# against targets config/targets/paper_targets.yaml and bags none: cost 1.11517 -> 1.11517.
# Fitted: none.
# Kept at prior: transmission.eccentric_ratio, transmission.reel_ratio,
# aes_link.added_mass_coefficient, aes_link.normal_drag_area, fin_link.mass,
# fin_link.added_mass_coefficient, fin_link.com_distance, fin_link.inertia, fin_link.normal_drag_area,
# fin_link.tangential_drag_area, reactive.trailing_edge_added_mass, reactive.fin_length.
# Not identifiable (by the data alone): transmission.eccentric_ratio (1σ = 70× the value; correlated
# with transmission.reel_ratio (singular value 1.3e-04 of the largest)), transmission.reel_ratio (1σ =
# 70× the value; correlated with transmission.eccentric_ratio (singular value 1.3e-04 of the
# largest)), aes_link.added_mass_coefficient (1σ = 3.9× the value), aes_link.normal_drag_area
# (negligible sensitivity; 1σ = 2.1e+04× the value), fin_link.mass (1σ = 74× the value; correlated
# with fin_link.added_mass_coefficient (singular value 3.8e-04 of the largest)),
# fin_link.added_mass_coefficient (1σ = 74× the value; correlated with fin_link.mass (singular value
# 3.8e-04 of the largest)), fin_link.com_distance (1σ = 1.7× the value), fin_link.inertia (1σ = 2.9×
# the value), fin_link.normal_drag_area (1σ = 5.1× the value), fin_link.tangential_drag_area
# (negligible sensitivity; 1σ = 2.6e+02× the value), reactive.trailing_edge_added_mass (1σ = 3× the
# value), reactive.fin_length (1σ = 2.1× the value).
# Everything else is the start file's. Provenance below; every key is required.
provenance:
  source: "fish-twin calibrate"
  date: "2026-12-16T18:52:46+00:00"
  start_parameters: "config/start/fish_model_md9.yaml"
  hydrodynamics: "morison_reactive"
  targets: "config/targets/paper_targets.yaml"
  bags: "none"
  cost_start: "1.11517"
  cost: "1.11517"
  free: "transmission.eccentric_ratio=0.02:0.95, transmission.reel_ratio=0.5:40:log, aes_link.added_mass_coefficient=1:300:log, aes_link.normal_drag_area=1e-07:0.001:log, fin_link.mass=0.003:0.1:log, fin_link.added_mass_coefficient=0.1:200:log, fin_link.com_distance=0.005:0.12:log, fin_link.inertia=1e-08:0.001:log, fin_link.normal_drag_area=1e-05:0.05:log, fin_link.tangential_drag_area=1e-08:0.001:log, reactive.trailing_edge_added_mass=0.001:5:log, reactive.fin_length=0.06:0.15:log"
  fitted: "none"
  not_identifiable: "transmission.eccentric_ratio (1σ = 70× the value; correlated with transmission.reel_ratio (singular value 1.3e-04 of the largest)), transmission.reel_ratio (1σ = 70× the value; correlated with transmission.eccentric_ratio (singular value 1.3e-04 of the largest)), aes_link.added_mass_coefficient (1σ = 3.9× the value), aes_link.normal_drag_area (negligible sensitivity; 1σ = 2.1e+04× the value), fin_link.mass (1σ = 74× the value; correlated with fin_link.added_mass_coefficient (singular value 3.8e-04 of the largest)), fin_link.added_mass_coefficient (1σ = 74× the value; correlated with fin_link.mass (singular value 3.8e-04 of the largest)), fin_link.com_distance (1σ = 1.7× the value), fin_link.inertia (1σ = 2.9× the value), fin_link.normal_drag_area (1σ = 5.1× the value), fin_link.tangential_drag_area (negligible sensitivity; 1σ = 2.6e+02× the value), reactive.trailing_edge_added_mass (1σ = 3× the value), reactive.fin_length (1σ = 2.1× the value)"
  starts: "1"
  prior: "transmission.eccentric_ratio~normal(0.05, 0.15), transmission.reel_ratio~lognormal(12.7791, 0.7), aes_link.added_mass_coefficient~lognormal(32.332, 0.7), aes_link.normal_drag_area~lognormal(1e-05, 0.7), fin_link.mass~lognormal(0.0055469, 0.7), fin_link.added_mass_coefficient~lognormal(37.191, 0.7), fin_link.com_distance~lognormal(0.02819, 0.7), fin_link.inertia~lognormal(0.00010707, 0.7), fin_link.normal_drag_area~lognormal(0.00125655, 0.7), fin_link.tangential_drag_area~lognormal(1e-06, 0.7), reactive.trailing_edge_added_mass~lognormal(0.21328, 0.7), reactive.fin_length~lognormal(0.12, 0.7)"
  prior_strength: "inf"
  kept_at_prior: "transmission.eccentric_ratio, transmission.reel_ratio, aes_link.added_mass_coefficient, aes_link.normal_drag_area, fin_link.mass, fin_link.added_mass_coefficient, fin_link.com_distance, fin_link.inertia, fin_link.normal_drag_area, fin_link.tangential_drag_area, reactive.trailing_edge_added_mass, reactive.fin_length"
  data_share: "transmission.eccentric_ratio=0.95, transmission.reel_ratio=0.05, aes_link.added_mass_coefficient=0.46, aes_link.normal_drag_area=0.00, fin_link.mass=0.41, fin_link.added_mass_coefficient=0.40, fin_link.com_distance=0.73, fin_link.inertia=0.26, fin_link.normal_drag_area=0.43, fin_link.tangential_drag_area=0.00, reactive.trailing_edge_added_mass=0.61, reactive.fin_length=0.88"
  cross_validation: "{\"scheme\": \"leave one group out\", \"folds\": 6, \"units\": 25, \"start_error\": 0.343488, \"start_worst_group\": \"sweep_kappa2_0.164 (0.495)\", \"strengths\": [0.0, 0.3, 3.0, 30.0, Infinity], \"chosen_strength\": Infinity, \"cv_error\": {\"0\": 0.492515, \"0.3\": 0.409026, \"3\": 0.381877, \"30\": 0.355698, \"inf\": 0.343488}, \"train_error\": {\"0\": 0.319494, \"0.3\": 0.333235, \"3\": 0.337929, \"30\": 0.341212, \"inf\": 0.343488}, \"worst_group\": \"sweep_kappa2_0.164 (0.495)\", \"held_out_errors\": {\"P_mean_4_131\": 0.385759, \"amp_ths_4_131\": 0.271563, \"amp_th1_4_131\": -0.00122, \"amp_th2_4_131\": 0.258054, \"thrust_4_131\": 0.003188, \"Eaes_max_4\": -0.132873, \"ths_min_016\": -0.32963, \"ths_max_016\": 0.712596, \"phs_max_016\": 0.343647, \"ths_min_1051\": -0.353741, \"ths_max_1051\": -0.171769, \"phs_max_1051\": -0.667155, \"k1max\": 0.015386, \"k1min_min\": -0.086345, \"k1min_max\": -0.139564, \"k1s_4_257\": 0.388648, \"tauJ_4_257\": 0.255105, \"k1s_6_1051\": -0.167552, \"tauJ_6_1051\": -0.279862, \"P_mean_6_1051\": 0.064201, \"var_opt_6_1051\": -0.010697, \"eta_6_1051\": 0.293837, \"k1s_range_min\": -0.370305, \"k1s_range_max\": 0.266933, \"tauJ_max_131\": 0.812322}}"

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
  eccentric_ratio: 0.05  # a = d1/d2 [-] calibrated (start 0.05)
  reel_ratio: 12.779069000000002  # g = R_D/r_w [-] calibrated (start 12.779069)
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
  added_mass_coefficient: 32.33200000000001  # c_m,1 [-] calibrated (start 32.332)
  com_distance: 0.0415           # l_c1 [m] from the tail base O
  inertia: 1.72225e-5            # I1 [kg m^2] about the centre of mass
  normal_drag_area: 9.999999999999999e-06  # c_d,1 S_y,1 [m^2] calibrated (start 1.0e-5)
  tangential_drag_area: 0.0      # c_f,1 S_x,1 [m^2]

fin_link:                        # link 2: PES + rigid caudal fin
  mass: 0.0055469  # m2 [kg] calibrated (start 5.5469e-3)
  added_mass_coefficient: 37.191000000000024  # c_m,2 [-] calibrated (start 37.191)
  com_distance: 0.02819  # l_c2 [m] from the hinge O2 calibrated (start 0.028190)
  inertia: 0.0001070699999999999  # I2 [kg m^2] calibrated (start 1.0707e-4)
  normal_drag_area: 0.0012565499999999997  # c_d,2 S_y,2 [m^2] calibrated (start 1.25655e-3)
  tangential_drag_area: 1.0000000000000004e-06  # c_f,2 S_x,2 [m^2] calibrated (start 1.0e-6)

reactive:                        # MODEL.md §9
  gauss_points: 4                # n, Gauss-Legendre strip points on the fin
  fin_length: 0.11999999999999998  # l2f [m], hinge to trailing edge calibrated (start 0.12)
  trailing_edge_added_mass: 0.21328000000000003  # m_TE [kg/m] calibrated (start 0.21328)

# Posterior covariance of the fitted parameters in their fitting scale (ln x for log-scaled ones):
# tune --interval propagates it to κ1*, its stock thickness and f_max.
uncertainty:
  parameters: [transmission.eccentric_ratio, transmission.reel_ratio, aes_link.added_mass_coefficient, aes_link.normal_drag_area, fin_link.mass, fin_link.added_mass_coefficient, fin_link.com_distance, fin_link.inertia,
    fin_link.normal_drag_area, fin_link.tangential_drag_area, reactive.trailing_edge_added_mass, reactive.fin_length]
  log: [false, true, true, true, true, true, true, true, true, true, true, true]
  covariance:
  - [0.0011616856236563217, -0.02321219486243937, 3.517799829699993e-05, 2.6015498160810565e-09, -5.341211849831968e-06, -5.669079156094372e-06, -4.037353014548284e-05, -1.2315038479336093e-05, 1.3042560951327231e-05,
    5.081655067815649e-11, -2.0329825101606344e-05, -2.6352427163243994e-05]
  - [-0.02321219486243936, 0.4646532253293483, -0.0005320900186580749, -2.719761494585453e-07, -0.00024275748460761556, -0.00022452886101152753, 0.0003912862697815125, -0.00011524078556316286, -0.0011000094715330633,
    -1.1387137447292366e-08, 0.0002068986376664867, 0.00012796177972125485]
  - [3.517799829693973e-05, -0.0005320900186568712, 0.26293308161193496, 8.504750854565862e-07, -0.06487627784957332, -0.05398669240750089, 0.07003263318734539, -0.024413485497921113, 0.029461357363549694,
    -3.333940408610119e-06, 0.004372863739599314, -0.008472585866240001]
  - [2.6015498160931395e-09, -2.7197614945878707e-07, 8.504750854566287e-07, 0.489999995797974, 1.2185587648150448e-07, 2.118777365844005e-07, -1.843190371831953e-06, 5.155079776884328e-07, -1.6415776804589093e-05,
    -5.329152689784023e-11, 2.556858553014228e-06, 2.589741591676798e-07]
  - [-5.341211849787411e-06, -0.00024275748460850824, -0.0648762778495731, 1.218558764814805e-07, 0.28775560349618834, -0.1998846062412504, -0.07066354501797549, 0.02758599249191283, 0.0007715909795824028,
    4.64471991651093e-07, 0.006415303501905129, 0.0024270182483400933]
  - [-5.669079156050164e-06, -0.00022452886101241237, -0.053986692407501, 2.118777365844228e-07, -0.1998846062412502, 0.2917014035461691, -0.06789695427853477, 0.03317393075319839, -0.0005408430677469564,
    7.348459681518419e-07, 0.006661474656915287, 0.003156857350325393]
  - [-4.03735301455563e-05, 0.0003912862697829801, 0.0700326331873451, -1.8431903718319567e-06, -0.0706635450179755, -0.06789695427853464, 0.13100760251296195, -0.10348013336485408, -0.017664707428617057,
    1.0629800154819097e-06, -0.021507620718971603, 0.0040963011263856096]
  - [-1.231503847927399e-05, -0.00011524078556440754, -0.024413485497921078, 5.155079776884357e-07, 0.027585992491912962, 0.033173930753198196, -0.10348013336485401, 0.36208227689341566, 0.008453402799428661,
    -3.449948292475356e-06, -0.00027297720534080023, -0.007525557217486101]
  - [1.3042560951155284e-05, -0.0011000094715296173, 0.02946135736354978, -1.6415776804589103e-05, 0.0007715909795817554, -0.000540843067747088, -0.017664707428616352, 0.008453402799428428, 0.27916055420795294,
    -5.904553246200894e-07, 0.14814624611505334, -0.1259962423712407]
  - [5.0816550677774653e-11, -1.138713744728472e-08, -3.3339404086101204e-06, -5.329152689783868e-11, 4.6447199165109506e-07, 7.348459681518398e-07, 1.0629800154819095e-06, -3.449948292475356e-06, -5.904553246200924e-07,
    0.48999999979726905, 2.602139783952885e-06, 1.3680943478048433e-07]
  - [-2.0329825101689675e-05, 0.00020689863766815944, 0.0043728637395997584, 2.556858553014227e-06, 0.00641530350190492, 0.006661474656914963, -0.02150762071897117, -0.0002729772053409477, 0.14814624611505342,
    2.6021397839528854e-06, 0.19207279824262666, -0.06987847905462923]
  - [-2.6352427163163637e-05, 0.00012796177971964576, -0.008472585866239746, 2.589741591676847e-07, 0.0024270182483400802, 0.003156857350325597, 0.004096301126385383, -0.007525557217485944, -0.12599624237124066,
    1.3680943478048316e-07, -0.06987847905462917, 0.06077108292342577]
