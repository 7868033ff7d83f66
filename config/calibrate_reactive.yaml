# Free parameters for `fish-twin calibrate --free-file config/calibrate_reactive.yaml`
# (hydrodynamics: morison_reactive, MODEL.md §9). Each entry: section.key=LOWER:UPPER[:log], SI units.
# These are the parameters MODEL.md §8 marks as identified (not measured in the paper).
free:
  - transmission.eccentric_ratio=0.02:0.95           # a = d1/d2 [-]
  - transmission.reel_ratio=0.5:40:log               # g = R_D/r_w [-]
  - aes_link.added_mass_coefficient=1:300:log        # c_m,1 [-]
  - aes_link.normal_drag_area=1e-7:1e-3:log          # c_d,1 S_y,1 [m^2]
  - fin_link.mass=3e-3:0.1:log                       # m2 [kg] (PES + rigid fin: a few grams at least)
  - fin_link.added_mass_coefficient=0.1:200:log      # c_m,2 [-]
  - fin_link.com_distance=0.005:0.12:log             # l_c2 [m]
  - fin_link.inertia=1e-8:1e-3:log                   # I2 [kg m^2]
  - fin_link.normal_drag_area=1e-5:0.05:log          # c_d,2 S_y,2 [m^2]
  - fin_link.tangential_drag_area=1e-8:1e-3:log      # c_f,2 S_x,2 [m^2]
  - reactive.trailing_edge_added_mass=1e-3:5:log     # m_TE [kg/m]
  - reactive.fin_length=0.06:0.15:log                # l2f [m] (hinge to trailing edge: the fish's size)
# Priors for MAP fitting (fish_twin.calibration.prior): centred on the start file's values (MODEL.md),
# widths in ln units for log-scaled parameters (0.7: a factor 2 at 1σ), in the unit otherwise.
# `--cv` chooses the strength λ from `strengths` (0: plain least squares) by held-out error.
prior:
  width: 0.7
  widths:
    transmission.eccentric_ratio: 0.15
  strengths: [0, 0.3, 3, 30, .inf]   # .inf: keep the start (no fit)
# `--cv` can also compare fitting only the K best-pinned directions (fish_twin.calibration.subspace),
# e.g. `directions: [1, 2, 3, all]` here or `--directions 1,2,3,all`: each K at every strength above.
# On the paper's 25 figures K = 1 predicts held-out items with 0.347 (leave one family out), the start 0.3435.
