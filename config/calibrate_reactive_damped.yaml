# Free parameters for `fish-twin calibrate --free-file config/calibrate_reactive_damped.yaml`
# (hydrodynamics: morison_reactive plus the PES joint damping c_s, spine.pes_damping, our extension).
# The MODEL.md §9 set of config/calibrate_reactive.yaml, and c_s. Each entry: section.key=LOWER:UPPER[:log].
free:
  - transmission.eccentric_ratio=0.02:0.95           # a = d1/d2 [-]
  - transmission.reel_ratio=0.5:40:log               # g = R_D/r_w [-]
  - aes_link.added_mass_coefficient=1:300:log        # c_m,1 [-]
  - aes_link.normal_drag_area=1e-7:1e-3:log          # c_d,1 S_y,1 [m^2]
  - fin_link.mass=3e-3:0.1:log                       # m2 [kg]
  - fin_link.added_mass_coefficient=0.1:200:log      # c_m,2 [-]
  - fin_link.com_distance=0.005:0.12:log             # l_c2 [m]
  - fin_link.inertia=1e-8:1e-3:log                   # I2 [kg m^2]
  - fin_link.normal_drag_area=1e-5:0.05:log          # c_d,2 S_y,2 [m^2]
  - fin_link.tangential_drag_area=1e-8:1e-3:log      # c_f,2 S_x,2 [m^2]
  - reactive.trailing_edge_added_mass=1e-3:5:log     # m_TE [kg/m]
  - reactive.fin_length=0.06:0.15:log                # l2f [m]
  - spine.pes_damping=1e-5:0.02:log                  # c_s [N m s]
# Priors as config/calibrate_reactive.yaml; c_s has no start value (the paper's model has none):
# centred on 1e-3 N m s (a damping ratio of ~0.1-0.3 at the soft PES), broad (1σ: a factor 4.5).
prior:
  width: 0.7
  widths:
    transmission.eccentric_ratio: 0.15
    spine.pes_damping: 1.5
  centres:
    spine.pes_damping: 1.0e-3
  strengths: [0, 0.3, 3, 30, .inf]
