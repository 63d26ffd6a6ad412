# Passenger-car synchronizer (single cone, strut detent), 2nd -> 3rd upshift.
# Every value lies inside the passenger-car column of physics.md section 4; the comment
# after each names its basis. SI units; angles only where the key says _deg.
preset: passenger_car
initial:
  input_speed_rad_s: 300.0      # clutch gear at ~2860 rpm before the upshift
  output_speed_rad_s: 210.0     # output at 60 km/h; dw0 = 90 rad/s (i2/i3 ~ 1.43)
shift:
  knob_force_n: 70.0            # knob force 40-100 N (physics.md s4)
model:
  input:
    inertia_kgm2: 0.015         # J1 0.002-0.02 kg m^2, clutch disc + countershaft reflected
    drag_viscous_nms: 0.001     # oil churning, input drag 0.1-1 N m in total
    drag_coulomb_nm: 0.2        # bearing and seal drag
  output:
    inertia_kgm2: 0.08          # hub + sleeve + output shaft
    drag_viscous_nms: 0.0
    drag_coulomb_nm: 0.0
  driveline:
    inertia_kgm2: 8.0           # 1400 kg car reflected to the output (physics.md s1)
    stiffness_nm_per_rad: 6000.0  # shuffle mode near 44 Hz with J5
    damping_nms_per_rad: 15.0
  cone:
    count: 1                    # single cone
    mean_radius_m: 0.036        # R_c 25-45 mm
    radius_step_m: 0.004
    half_angle_deg: 6.5         # alpha 6-7 deg
    width_m: 0.008              # cone face width
    friction_coefficient: 0.10  # mu_c 0.08-0.12 in oil
    friction_slope_s_per_rad: 0.0
    static_friction_coefficient: 0.12
    friction_table_slip_rad_s: []
    friction_table_mu: []
    oil_film_drag_nms: 0.0005   # oil film between cone and ring
  chamfer:
    ring_pointing_angle_deg: 115.0   # 2 delta 100-130 deg
    ring_friction_coefficient: 0.08  # mu_i 0.06-0.12
    ring_radius_m: 0.040
    gear_pointing_angle_deg: 115.0
    gear_friction_coefficient: 0.08
    gear_radius_m: 0.042
  gear:
    dog_teeth: 32               # 27-40 dog teeth
    backlash_deg: 1.0
    tip_land_deg: 0.4
    contact_stiffness_n_per_m: 2.0e6   # tooth + spline compliance seen by the sleeve
    contact_damping_ns_per_m: 400.0
    clash_speed_threshold_rad_s: 10.0
  ring:
    mass_kg: 0.06               # ring mass 30-100 g
    inertia_kgm2: 8.0e-5
    axial_gap_m: 0.0006
    index_play_deg: 2.5         # about a quarter of a ring tooth pitch
    axial_stiffness_n_per_m: 0.0
    boost_angle_deg: 0.0        # no boost surfaces
  sleeve:
    mass_kg: 0.35               # sleeve mass 0.2-0.6 kg
    drag_viscous_ns_per_m: 2.0
    ring_chamfer_position_m: 0.0022
    gear_chamfer_position_m: 0.0050
    travel_m: 0.0090            # neutral to end stop 8-11 mm
  detent:
    kind: strut
    count: 3
    mass_kg: 0.03
    spring_stiffness_n_per_m: 12000.0  # release force 132 N (50-150 N)
    preload_compression_m: 0.002
    max_compression_m: 0.001
    ramp_angle_deg: 45.0
    friction_coefficient: 0.1
    neutral_hold_force_n: 20.0
  linkage:
    ratio: 6.0                  # lever ratio 5-8:1
    efficiency: 0.9
    stiffness_n_per_m: 200000.0 # cable/rail compliance at the sleeve (Kim et al.)
    damping_ns_per_m: 600.0
    mass_kg: 6.0                # knob + hand (~0.17 kg) times ratio^2, plus fork
  actuation:
    servo_stiffness_n_per_m: 300000.0  # position loop near 100 Hz on the sleeve + fork
    servo_damping_ns_per_m: 1000.0     # about critically damped
    max_force_n: 800.0
  thermal:
    specific_heat_j_per_kgk: 450.0   # steel ring with friction lining
    heat_transfer_w_per_k: 2.0
    oil_temperature_k: 353.15        # 80 degC oil
  numerics:
    max_step_s: 0.001           # RK4; fastest smooth mode is the driveline near 44 Hz
    contact_step_s: 1.0e-4      # sleeve on the tooth contact near 380 Hz
    event_tolerance_s: 1.0e-8
