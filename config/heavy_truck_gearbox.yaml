# Heavy-truck 6-speed main box (no range or splitter group) with the truck synchronizer
# of config/heavy_truck.yaml on every sleeve (double cone, servo-assisted linkage).
# The comment after each value names its basis. SI units; angles only where the key
# says _deg. Shift plan and start speed for `synchro_sim gearbox`.
preset: heavy_truck_gearbox
initial:
  output_speed_rad_s: 20.0      # output shaft of a truck starting off in first
shift:
  knob_force_n: 150.0           # knob force 100-200 N, servo assisted
  select_force_n: 40.0          # select effort of a truck lever
  force_rate_n_per_s: 1500.0    # 150 N in 0.1 s
  clutch_time_s: 0.1            # heavier pedal and clutch brake-free release
  settle_s: 0.2
  max_shift_s: 3.0              # a truck shift not done in 3 s has failed
model:
  gearbox:
    ratios: [6.75, 3.84, 2.33, 1.47, 1.00, 0.78]   # a 6-speed truck main box (direct 5th)
    input_inertia_kgm2: 0.15    # clutch discs 0.08-0.12 + input shaft + countershaft
    idler_inertias_kgm2: [0.03, 0.03, 0.025, 0.02, 0.01, 0.015]   # large idlers, 5th direct
    input_drag_viscous_nms: 0.01    # oil churning of a truck box
    input_drag_coulomb_nm: 3.0      # input drag 2-10 N m
    engaged_detent_force_n: 120.0   # rail detent of a truck box at the sleeve
    dog_back_taper_deg: 3.0         # back taper 2-4 deg
    coupling_step_s: 0.001
  clutch:
    drag_torque_nm: 3.0             # residual drag of a twin-plate truck clutch 2-5 N m
    capacity_nm: 3000.0             # 1.3 x a 2300 N m engine
    damper_stiffness_nm_per_rad: 8000.0  # truck disc damper ~140 N m/deg (100-200)
    damper_damping_nms_per_rad: 20.0     # damper friction as damping (at least k * 1 ms)
  engine:
    inertia_kgm2: 3.0               # heavy-duty crankshaft + flywheel 2.5-4 kg m^2
    idle_speed_rad_s: 63.0          # 600 rpm
    governor_gain_nms: 40.0         # 400 N m at 10 rad/s below idle
    max_torque_nm: 2300.0           # a 13 l engine
    friction_nm: 120.0              # motoring friction of a 13 l engine
  selector:
    plane_spacing_m: 0.04           # long truck lever
    neutral_plane: 1
    mass_kg: 1.5                    # lever, hand and select rod at the knob
    centring_stiffness_n_per_m: 800.0
    damping_ns_per_m: 60.0
    band_m: 0.005
  output:
    inertia_kgm2: 1.0
  driveline:
    inertia_kgm2: 400.0             # loaded truck reflected to the gearbox output
    stiffness_nm_per_rad: 30000.0
    damping_nms_per_rad: 200.0
  cone:
    count: 2                        # double cone on every sleeve
    mean_radius_m: 0.065            # R_c 45-80 mm
    radius_step_m: 0.006
    half_angle_deg: 7.0             # alpha 6-7.5 deg
    width_m: 0.012
    friction_coefficient: 0.11      # mu_c 0.08-0.14
    static_friction_coefficient: 0.13
    oil_film_drag_nms: 0.002        # larger cones, more oil film
  chamfer:
    ring_pointing_angle_deg: 110.0  # 2 delta 100-130 deg
    ring_radius_m: 0.075
    gear_pointing_angle_deg: 110.0
    gear_radius_m: 0.080
  gear:
    dog_teeth: 48                   # 40-60 dog teeth
    backlash_deg: 0.8
    tip_land_deg: 0.3
    contact_stiffness_n_per_m: 5.0e6
    contact_damping_ns_per_m: 1500.0
  ring:
    mass_kg: 0.35                   # ring mass 0.2-0.5 kg
    inertia_kgm2: 0.0015
    axial_gap_m: 0.0008
    index_play_deg: 2.0
  sleeve:
    mass_kg: 2.0                    # sleeve mass 1-3 kg
    drag_viscous_ns_per_m: 5.0
    ring_chamfer_position_m: 0.0030
    gear_chamfer_position_m: 0.0070
    travel_m: 0.0130                # neutral to end stop 10-15 mm
  detent:
    count: 4
    mass_kg: 0.08
    spring_stiffness_n_per_m: 20000.0  # release force 293 N (100-300 N)
    neutral_hold_force_n: 60.0
  linkage:
    ratio: 18.0                     # lever ratio times servo assistance: 150 N -> 2.5 kN
    efficiency: 0.92
    stiffness_n_per_m: 1.0e6        # servo and rail compliance at the sleeve
    damping_ns_per_m: 4000.0
    mass_kg: 20.0                   # lever, servo piston and fork reflected to the sleeve
  thermal:
    heat_transfer_w_per_k: 5.0
  gear_1:                           # 1/2 of a truck box: triple cone for the 6.75 first
    cone: {count: 3, mean_radius_m: 0.070, radius_step_m: 0.006}
  gear_2:
    cone: {count: 3, mean_radius_m: 0.070, radius_step_m: 0.006}
