# Heavy-truck synchronizer (double cone, strut detent, servo-assisted linkage), upshift.
# Every value lies inside the heavy-truck column of physics.md section 4; the comment
# after each names its basis. Keys not given take the passenger-car defaults of the model.
preset: heavy_truck
initial:
  input_speed_rad_s: 200.0      # clutch gear before the upshift
  output_speed_rad_s: 140.0     # dw0 = 60 rad/s
shift:
  knob_force_n: 150.0           # knob force 100-200 N, servo assisted
model:
  input:
    inertia_kgm2: 1.2           # J1 0.2-1.5 kg m^2
    drag_viscous_nms: 0.01
    drag_coulomb_nm: 3.0        # input drag 2-10 N m
  output:
    inertia_kgm2: 1.0
  driveline:
    inertia_kgm2: 400.0         # loaded truck reflected to the gearbox output
    stiffness_nm_per_rad: 30000.0
    damping_nms_per_rad: 200.0
  cone:
    count: 2                    # double cone
    mean_radius_m: 0.065        # R_c 45-80 mm
    radius_step_m: 0.006
    half_angle_deg: 7.0         # alpha 6-7.5 deg
    width_m: 0.012
    friction_coefficient: 0.11  # mu_c 0.08-0.14
    static_friction_coefficient: 0.13
  chamfer:
    ring_pointing_angle_deg: 110.0   # 2 delta 100-130 deg
    ring_friction_coefficient: 0.08  # mu_i 0.06-0.12
    ring_radius_m: 0.075
    gear_pointing_angle_deg: 110.0
    gear_friction_coefficient: 0.08
    gear_radius_m: 0.080
  gear:
    dog_teeth: 48               # 40-60 dog teeth
    backlash_deg: 0.8
    tip_land_deg: 0.3
    contact_stiffness_n_per_m: 5.0e6
    contact_damping_ns_per_m: 1500.0
  ring:
    mass_kg: 0.35               # ring mass 0.2-0.5 kg
    inertia_kgm2: 0.0015
    axial_gap_m: 0.0008
    index_play_deg: 2.0
  sleeve:
    mass_kg: 2.0                # sleeve mass 1-3 kg
    drag_viscous_ns_per_m: 5.0
    ring_chamfer_position_m: 0.0030
    gear_chamfer_position_m: 0.0070
    travel_m: 0.0130            # neutral to end stop 10-15 mm
  detent:
    count: 4
    mass_kg: 0.08
    spring_stiffness_n_per_m: 20000.0  # release force 293 N (100-300 N)
    preload_compression_m: 0.002
    max_compression_m: 0.001
    ramp_angle_deg: 45.0
    neutral_hold_force_n: 60.0
  linkage:
    ratio: 18.0                 # lever ratio times servo assistance: 150 N -> 2.5 kN
    efficiency: 0.92
    stiffness_n_per_m: 1.0e6    # servo and rail compliance at the sleeve
    damping_ns_per_m: 4000.0
    mass_kg: 20.0               # lever, servo piston and fork reflected to the sleeve
  thermal:
    specific_heat_j_per_kgk: 450.0
    heat_transfer_w_per_k: 5.0
