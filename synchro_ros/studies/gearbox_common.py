"""What the gearbox studies share: the preset names and the vehicle around the box."""

from synchro_ros.io.gearbox_config import GearboxPreset, load_gearbox_preset

# synchro_study's --preset names the synchronizer presets; the gearbox studies take the
# gearbox preset of the same vehicle (or a gearbox preset name or YAML file).
GEARBOX_OF = {'passenger_car': 'passenger_car_6speed', 'heavy_truck': 'heavy_truck_gearbox'}
# Final drive ratio and rolling radius [m], to state speeds as vehicle speeds (assumed:
# a front-drive car, a 4x2 tractor on 315/80 R22.5 tyres).
VEHICLE = {'passenger_car_6speed': (3.9, 0.31), 'heavy_truck_gearbox': (3.4, 0.52)}


def load(preset: str) -> GearboxPreset:
    """Return the gearbox preset for ``preset`` (a synchronizer preset maps to its box)."""
    return load_gearbox_preset(GEARBOX_OF.get(preset, preset))


def km_h(pr: GearboxPreset, output_speed_rad_s: float) -> float:
    """Return the vehicle speed [km/h] at an output shaft speed."""
    final, radius = VEHICLE.get(pr.name, VEHICLE['passenger_car_6speed'])
    return output_speed_rad_s / final * radius * 3.6


def output_speed(pr: GearboxPreset, km_h_value: float) -> float:
    """Return the output shaft speed [rad/s] at a vehicle speed."""
    final, radius = VEHICLE.get(pr.name, VEHICLE['passenger_car_6speed'])
    return km_h_value / 3.6 / radius * final
