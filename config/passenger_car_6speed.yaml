# Passenger-car 6-speed manual gearbox (front-drive, two-shaft layshaft type), the
# synchronizer of config/passenger_car.yaml on every sleeve, 1/2 triple cone, 3/4 double.
# The comment after each value names its basis. SI units; angles only where the key
# says _deg. Shift plan and start speed for `synchro_sim gearbox`.
preset: passenger_car_6speed
initial:
  output_speed_rad_s: 40.0      # output shaft at ~20 km/h in first (wheel ~ output/3.9)
shift:
  knob_force_n: 70.0            # knob force 40-100 N (physics.md s4)
  select_force_n: 25.0          # select effort 10-40 N across the gate (Kim et al.)
  force_rate_n_per_s: 1500.0    # a brisk driver reaches 70 N in about 50 ms
  clutch_time_s: 0.05           # pedal down / up in about 50 ms
  settle_s: 0.1                 # clutch closed between shifts
  max_shift_s: 2.0              # a shift not done in 2 s has failed
model:
  gearbox:
    ratios: [3.58, 2.02, 1.35, 1.03, 0.84, 0.69]   # a typical 6-speed FWD box, 1st..6th
    input_inertia_kgm2: 0.006   # clutch disc 0.003-0.005 + input shaft and layshaft
    idler_inertias_kgm2: [0.0003, 0.0004, 0.0005, 0.0006, 0.0007, 0.0008]  # idlers grow with gear
    input_drag_viscous_nms: 0.002   # oil churning of the input side, ~0.2 N m at 100 rad/s
    input_drag_coulomb_nm: 0.3      # bearings and seals
    drag_table_speed_rad_s: [0.0, 100.0, 200.0, 400.0, 600.0]   # measured-style churning drag
    drag_table_torque_nm: [0.2, 0.5, 0.8, 1.3, 1.7,              # at 40 degC oil (thicker)
                           0.1, 0.3, 0.5, 0.8, 1.1]              # at 80 degC oil
    drag_table_temperature_k: [313.15, 353.15]
    engaged_detent_force_n: 40.0    # rail detent of an engaged gear at the sleeve, 20-60 N
    dog_back_taper_deg: 3.0         # back taper 2-4 deg keeps a loaded gear in
    coupling_step_s: 0.001          # torques around the kernel updated every 1 ms
  clutch:
    drag_torque_nm: 0.5             # residual drag of an open dry clutch 0.2-1 N m
    capacity_nm: 300.0              # 1.2-1.5 x a 220 N m engine
    damper_stiffness_nm_per_rad: 800.0  # disc torsional damper ~14 N m/deg (10-20)
    damper_damping_nms_per_rad: 2.0     # damper friction as damping (at least k * 1 ms)
  engine:
    inertia_kgm2: 0.15              # crankshaft + dual-mass flywheel 0.1-0.2 kg m^2
    idle_speed_rad_s: 84.0          # 800 rpm
    governor_gain_nms: 3.0          # idle governor: 30 N m at 10 rad/s below idle
    max_torque_nm: 250.0            # a 2.0 l engine
    friction_nm: 15.0               # motoring friction 10-25 N m
  selector:
    plane_spacing_m: 0.02           # knob travel between planes 15-25 mm
    neutral_plane: 1                # the springs centre the knob on the 3/4 plane
    mass_kg: 0.6                    # knob, hand and select cable at the knob
    centring_stiffness_n_per_m: 600.0   # 12 N to hold the 1/2 plane against the spring
    damping_ns_per_m: 25.0
    band_m: 0.003                   # the finger enters a rail within 3 mm of its plane
  output:
    inertia_kgm2: 0.08              # hubs + sleeves + output shaft
  driveline:
    inertia_kgm2: 8.0               # 1400 kg car reflected to the output (as passenger_car)
    stiffness_nm_per_rad: 6000.0    # shuffle mode near 44 Hz
    damping_nms_per_rad: 15.0
  cone:                             # every side unless gear_<m> says otherwise
    count: 1
    mean_radius_m: 0.036            # R_c 25-45 mm
    half_angle_deg: 6.5             # alpha 6-7 deg
    friction_coefficient: 0.10      # mu_c 0.08-0.12 in oil
    static_friction_coefficient: 0.12
    oil_film_drag_nms: 0.0005       # oil film between cone and ring (drags the neutral rings)
  sleeve:
    mass_kg: 0.35                   # sleeve mass 0.2-0.6 kg
    ring_chamfer_position_m: 0.0022
    gear_chamfer_position_m: 0.0050
    travel_m: 0.0090                # neutral to end stop 8-11 mm
  linkage:
    ratio: 6.0                      # lever ratio 5-8:1
    efficiency: 0.9
    stiffness_n_per_m: 200000.0     # cable/rail compliance at the sleeve (Kim et al.)
    damping_ns_per_m: 600.0
    mass_kg: 6.0                    # knob + hand times ratio^2, plus fork
  gear_1:                           # 1/2: triple cone (the largest speed step, Liu & Tseng)
    cone: {count: 3, mean_radius_m: 0.040, radius_step_m: 0.004}
  gear_2:
    cone: {count: 3, mean_radius_m: 0.040, radius_step_m: 0.004}
  gear_3:                           # 3/4: double cone
    cone: {count: 2, mean_radius_m: 0.038, radius_step_m: 0.004}
  gear_4:
    cone: {count: 2, mean_radius_m: 0.038, radius_step_m: 0.004}
